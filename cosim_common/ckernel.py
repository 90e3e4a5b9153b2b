"""A compiled kernel: one C source built into a plain shared library, loaded with ctypes.

The pattern of the vehicle's kernel (``vehicle_fmu/kernel.py``, ``kernel_build.py``, issues 12
and 17), written once for any physics package (the joint's uses it: ``mbej_fmu/kernel.py``).

Build (:class:`KernelBuild`; no numpy, no other import of this project: ``setup.py`` runs it in a
bare build environment).  One set of flags for every build path (``pip install .``, the FMU build,
a test session's build): ``-ffp-contract=off`` keeps every multiply and add a separately rounded
IEEE operation (no fused multiply-add where the hardware has it), nothing like ``-ffast-math``
(reassociation); ``-fno-math-errno`` only drops the ``errno`` bookkeeping of ``sqrt`` and friends.
The library records the SHA-256 of its source (``KERNEL_HASH``) and its flags
(``KERNEL_FLAGS``), and the writing is atomic.

Loading (:class:`Kernel`).  A library beside the source (``<stem>*.so``: the plain name of a
source tree or an FMU first, then pip's) is used only if its recorded source hash equals that of
the source beside it, its flags are the build's and its layout version is the loader's; otherwise
it is refused with the reason.  Selection (:meth:`Kernel.select`), the first that is set: the
``impl`` argument, the module switch :meth:`Kernel.set_default`, the environment variable; each
``"auto"`` (compiled if it loads, else Python), ``"c"`` (compiled, an error if it cannot be loaded)
or ``"python"``.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
from pathlib import Path

# the elementary functions of our own (asin, log, exp, expm1, sin, cos: fdlibm's, the same bits on every
# platform, where the C libraries' round differently: issue 29), compiled into every C model that calls them
PMATH_DIR = Path(__file__).resolve().parent / "c"
PMATH_SOURCES = tuple(PMATH_DIR / f"pmath_{part}.c" for part in ("asin_log", "exp", "trig", "rem_pio2", "scalbn"))
PMATH_HEADERS = (PMATH_DIR / "pmath.h", PMATH_DIR / "pmath_internal.h", PMATH_DIR / "clock.h")  # clock.h: clock.py in C
CFLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno", "-fvisibility=hidden", "-Wall")
LDFLAGS = ("-shared", "-lm")
IMPLS = ("auto", "c", "python")


class BuildError(RuntimeError):
    """A compiler ran and failed (a broken ``$CC``, a missing header, too few file descriptors): the
    message names what was compiled, the command and the compiler's last lines."""


def _failed(what, cmd, run):
    out = "\n".join((run.stdout + run.stderr).strip().splitlines()[-8:])
    return BuildError(f"compiling the {what} failed (the compiler {cmd[0]!r} exited with {run.returncode}"
                      f"{'; $CC = ' + repr(os.environ['CC']) if 'CC' in os.environ else ''}): {' '.join(cmd)}"
                      + (f"\n{out}" if out else " (it printed nothing)"))


def find_compiler():
    """The C compiler: ``$CC`` (its first word; None if not found), else ``cc`` or ``gcc``.  Every
    build of this project (the kernels, the FMU loader, the native FMUs) finds it here."""
    if "CC" in os.environ:
        cc = os.environ["CC"].split()
        return shutil.which(cc[0]) if cc else None
    return shutil.which("cc") or shutil.which("gcc")


def compiler_command(cc=None):
    """The compiler's command words: ``cc`` (default `find_compiler`) and the rest of ``$CC``
    (``CC="ccache gcc"``: ccache's path and ``gcc``); None without a compiler."""
    cc = cc or find_compiler()
    if cc is None:
        return None
    return [cc, *(os.environ.get("CC", "").split()[1:] if "CC" in os.environ else [])]


@functools.lru_cache(maxsize=None)
def required_compiler(cc=None):
    """`compiler_command`, or RuntimeError saying there is none."""
    cmd = compiler_command(cc)
    if cmd is None:
        raise RuntimeError("no C compiler found (set CC, or install cc/gcc)")
    return cmd


def compile_library(command, dest, what):
    """Run the compiler command ``command(tmp)`` (a list; it writes the library ``tmp``) and put its
    library at ``dest`` atomically (a process loading the old library keeps its copy); BuildError
    naming ``what``, the command and its output if it fails.  Returns ``dest`` as a Path."""
    dest = Path(dest)
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    cmd = command(tmp)
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0 or not tmp.exists():
        tmp.unlink(missing_ok=True)
        raise _failed(what, cmd, run)
    os.replace(tmp, dest)
    return dest


@functools.lru_cache(maxsize=None)
def tool_version(cmd):
    """The first line a compiler prints of its version (``cmd`` a tuple, e.g. ``("gcc", "--version")``),
    once per process (every staleness check digests it; starting zig costs ~30 ms: a warm ``run`` asked
    8 times, 75 ms, before this cache); None if it cannot be told."""
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    lines = (run.stdout or run.stderr).strip().splitlines()
    return lines[0] if run.returncode == 0 and lines else None


def write_generated(folder, name, text):
    """Write a generated header ``name`` with ``text`` into ``folder``; returns its path."""
    path = Path(folder) / name
    path.write_text(text)
    return path


def source_items(paths, generated_name, generated_text):
    """(name, bytes) of everything a C model is compiled from: its sources and headers, and its generated
    header (what a build hashes)."""
    return [(p.name, p.read_bytes()) for p in paths] + [(generated_name, generated_text.encode())]


class KernelBuild:
    """How one C source is built: ``source`` (Path), ``library`` (file name in a source tree and in
    an FMU's resources), ``what`` (a name for messages), ``folder`` (where the library is looked
    for: default the source's)."""

    def __init__(self, source, library, what, cflags=CFLAGS, ldflags=LDFLAGS, folder=None):
        self.source = Path(source).resolve()
        self.folder = self.source.parent if folder is None else Path(folder)  # where the libraries are
        self.library = library
        self.what = what
        self.cflags, self.ldflags = list(cflags), list(ldflags)

    def source_hash(self):
        """First 16 hex digits of the SHA-256 of the source, compiled into the library."""
        return hashlib.sha256(self.source.read_bytes()).hexdigest()[:16]

    def flags_text(self):
        """The flags as the library records them: compiler flags, then linker flags."""
        return " ".join(self.cflags + self.ldflags)

    def compile(self, dest, cc=None):
        """Compile the source into the shared library ``dest``; returns ``dest`` as a Path.

        ``cc``: the compiler (default :func:`find_compiler`); raises ``RuntimeError`` if there is
        none or it fails."""
        cc = required_compiler(cc)
        return compile_library(lambda tmp: [*cc, *self.cflags, f'-DKERNEL_HASH="{self.source_hash()}"',
                                            f'-DKERNEL_FLAGS="{self.flags_text()}"', "-o", str(tmp),
                                            str(self.source), *self.ldflags], dest, self.what)


class Kernel:
    """The loaded library of a `KernelBuild`, found once per process, and the selection.

    ``build``: a `KernelBuild`, or any object with its ``source`` (the file whose presence means a
    source tree, where the hash is checked), ``library``, ``what``, ``source_hash()`` and
    ``flags_text()``, and optionally ``folder`` (where the libraries are, default the source's);
    ``prefix``: of the exported ``<prefix>_source_hash``, ``_build_flags``, ``_layout`` (a text
    ``version=<n> name=<int> ...``); ``env``: the selection variable; ``bind(lib)``: sets the
    ``argtypes``/``restype`` of the other functions; ``layout_version``: what ``version=`` must be,
    or a function returning the whole layout text the library must have; ``check(lib)``: optional,
    a reason why this machine should not use the library ("" if none).  Both physics packages load
    their kernels through this class (``vehicle_fmu.kernel``, ``mbej_fmu.kernel``).
    """

    def __init__(self, build, prefix, env, layout_version, bind, check=None):
        self.build, self.prefix, self.env = build, prefix, env
        self.layout_version, self._bind, self._check = layout_version, bind, check
        self._default = None   # set_default()
        self._state = None     # (lib, layout, path, reason) once searched

    def _open(self, path):
        """(lib, layout) of the library at ``path``, or raise OSError/RuntimeError saying why not."""
        lib = ctypes.CDLL(str(path))
        p = self.prefix
        for name in ("source_hash", "build_flags", "layout"):
            fn = getattr(lib, f"{p}_{name}")
            fn.argtypes, fn.restype = [], ctypes.c_char_p
        built_from = getattr(lib, f"{p}_source_hash")().decode()
        b = self.build
        if b.source.exists() and built_from != b.source_hash():
            raise RuntimeError(f"{path.name} was built from another source (hash {built_from or 'none'}, "
                               f"{b.source.name} here: {b.source_hash()}): rebuild it")
        flags = getattr(lib, f"{p}_build_flags")().decode()
        if flags != b.flags_text():
            raise RuntimeError(f"{path.name} was compiled with other flags ({flags or 'none recorded'!r}, "
                               f"the build's: {b.flags_text()!r}): rebuild it")
        text = getattr(lib, f"{p}_layout")().decode()
        if callable(self.layout_version) and text != self.layout_version():
            raise RuntimeError(f"{path.name} has another array layout than this source's ({text[:40]}...): "
                               f"rebuild it")
        layout = {}
        for item in text.split():
            k, v = item.split("=")
            layout[k] = int(v)
        if not callable(self.layout_version) and layout.get("version") != self.layout_version:
            raise RuntimeError(f"{path.name} has layout version {layout.get('version')}, "
                               f"expected {self.layout_version}")
        self._bind(lib)
        why = self._check(lib) if self._check is not None else ""
        if why:
            raise RuntimeError(why)
        return lib, layout

    def _candidates(self):
        stem = Path(self.build.library).stem
        found = Path(getattr(self.build, "folder", self.build.source.parent)).glob(f"{stem}*.so")
        return sorted(found, key=lambda p: (p.name != self.build.library, p.name))

    def _search(self):
        if self._state is None:
            reasons = []
            if platform.system() != "Linux":
                reasons.append(f"no compiled {self.build.what} for {platform.system()} (Linux only)")
            else:
                for path in self._candidates():
                    try:
                        lib, layout = self._open(path)
                    except (OSError, RuntimeError, AttributeError, ValueError) as e:
                        reasons.append(f"{path.name}: {e}")
                        continue
                    self._state = (lib, layout, path, "")
                    return self._state
                if not reasons:
                    src = self.build.source
                    reasons.append(f"no compiled {self.build.what} beside {src.parent.name}/{src.name} (build it "
                                   f"with pip install . or its kernel_build.py)")
            self._state = (None, None, None, "; ".join(reasons))
        return self._state

    def load(self, path):
        """Use the library at ``path`` from now on (tests, a library built elsewhere); raises if it
        cannot be used.  Returns its path."""
        lib, layout = self._open(Path(path))
        self._state = (lib, layout, Path(path), "")
        return Path(path)

    def library(self):
        """The loaded ctypes library, or None."""
        return self._search()[0]

    def layout(self):
        """The library's layout (name -> int)."""
        return self._search()[1]

    def status(self):
        """What was found: {"available": bool, "path": str or None, "reason": str (why not)}."""
        lib, _, path, reason = self._search()
        return {"available": lib is not None, "path": None if path is None else str(path), "reason": reason}

    def set_default(self, impl):
        """Module switch: ``"auto"``, ``"c"``, ``"python"``, or None (back to the environment)."""
        if impl is not None and impl not in IMPLS:
            raise ValueError(f"{self.build.what} {impl!r}: expected one of {', '.join(IMPLS)}")
        self._default = impl

    def requested(self, impl=None):
        """The implementation asked for: ``impl``, else the module switch, else the environment
        variable, else ``"auto"``."""
        for value, where in ((impl, "impl"), (self._default, "set_default"), (os.environ.get(self.env), self.env)):
            if value:
                value = value.strip().lower()
                if value not in IMPLS:
                    raise ValueError(f"{where} = {value!r}: expected one of {', '.join(IMPLS)}")
                return value
        return "auto"

    def select(self, impl=None):
        """``"c"`` or ``"python"``: what a new instance runs on (see the module docstring)."""
        want = self.requested(impl)
        if want == "python":
            return "python"
        if self.library() is not None:
            return "c"
        if want == "c":
            raise RuntimeError(f"the compiled {self.build.what} was asked for but cannot be used: "
                               f"{self.status()['reason']}")
        return "python"

    def describe(self, impl, what):
        """One line for logs: which implementation runs ``what`` and where from."""
        if impl == "c":
            return f"{what}: compiled kernel ({self.status()['path']})"
        why = "asked for" if self.requested() == "python" else self.status()["reason"]
        return f"{what}: pure Python ({why})"
