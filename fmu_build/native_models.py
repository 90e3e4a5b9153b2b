"""Build the native vehicle FMUs (issue 19): the C model of ``vehicle_fmu/c/`` behind the generic FMI
layer of ``fmu_build/fmi/``, no Python inside.

* ``fmus/vehicle-native.fmu``: FMI 2.0 co-simulation, model identifier ``MbejVehicleNative``,
  binaries ``linux64``, ``win64`` and ``darwin64`` (one universal Mach-O of the x86_64 and arm64 slices:
  FMI 2.0 names no arm64 folder, and fmpy on Apple silicon reads ``darwin64``).  FMI 2.0 has no
  name for aarch64 Linux (fmpy reads ``linux64`` there, Reference-FMUs build FMI 2.0 for x86 only),
  so that platform is in the FMI 3.0 FMU only.
* ``fmus/vehicle-native-fmi3.fmu``: FMI 3.0 co-simulation, the same identifier, binaries
  ``x86_64-linux``, ``aarch64-linux``, ``x86_64-windows``, ``x86_64-darwin``, ``aarch64-darwin``.

One shared library per platform exports both the fmi2 and the fmi3 functions (``fmu_core.c`` is
version-independent; ``fmi2_functions.c``, ``fmi3_functions.c`` are thin): each platform is compiled
once and goes into both FMUs.  Both model descriptions come from the interface table
(``vehicle_fmu/interface.py``, `fmu_build.model_description.native_model_description`), so the
variables, value references (row index, as pythonfmu numbers them), units, start values,
causalities, descriptions and output dependencies are the pythonfmu vehicle's; the FMI 3.0 one adds
the independent variable ``time``.  The C config (``config.h``: where each variable lives in the
model's array, the model's functions, the token, the build id) is generated from the same table.

The binary of the host's platform is compiled with the system C compiler, the others with zig (the
``ziglang`` wheel, ``python -m ziglang cc -target ...``); without zig only the host's platform is
built and the log says which were left out.  Every binary is compiled with the flags of
``vehicle_fmu.kernel_build`` (``-ffp-contract=off``: the ctypes kernel's arithmetic), the FMI
headers are fmpy's (``fmpy/c-code``), and the physics links only libc and libm.  Each FMU is
checked with ``fmpy.validation.validate_fmu`` and rebuilt only when its inputs change (a stamp
``<name>.fmu.sha256`` beside it, like `fmu_build.pythonfmu_fmus`).

    python -m fmu_build.native_models [--out-dir fmus] [--force]
"""
from __future__ import annotations

import hashlib
import importlib
import json
import os
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from .build_lock import build_lock

from fmu_build.platforms import PLATFORMS, _compilers_text, plan, universal_macho

HERE = Path(__file__).resolve().parent
NATIVE_DIR = HERE / "fmi"  # the FMI 2.0 / 3.0 layer, written once for both models
CORE_SOURCES = tuple(NATIVE_DIR / f for f in ("fmu_core.c", "fmu_step.c", "fmu_support.c", "fmu_states.c",
                                           "fmi2_functions.c", "fmi3_functions.c", "fmi3_unsupported.c"))
CORE_HEADERS = (NATIVE_DIR / "fmu_core.h",)
BUILD_MODULES = tuple(HERE / f for f in ("native_models.py", "model_description.py"))
FORMAT = 1  # of the stamp
DIGESTS_KEPT = 64  # input digests kept in the cache folder (`_store_digest`) [-]


@dataclass(frozen=True)
class NativeModel:
    """What the generic FMI layer needs to know of a model."""

    name: str                 # fmus/<name>.fmu (FMI 2.0) and fmus/<name>-fmi3.fmu (FMI 3.0)
    model_name: str           # modelName
    model_identifier: str     # binaries/<platform>/<model_identifier>.<ext>
    interface: str            # module with INTERFACE (the interface table)
    layout: str               # module with SIZE and offset_of(source): where each variable lives
    build: str                # module with the model's sources, CFLAGS, generated header (kernel_build)
    header: str               # the model's C header
    hooks: dict = field(default_factory=dict)  # MODEL_<HOOK>(...) -> the model's call
    # module:function writing the model's resources for the default design into a folder, given the
    # instantiation token ({archive name under resources/: path}); None: no resources
    resources: str | None = None
    flags: tuple = ()         # further MODEL_ flags for config.h (e.g. "OWN_TOKEN")


VEHICLE = NativeModel(
    "vehicle-native", "MbejVehicleNative", "MbejVehicleNative", "vehicle_fmu.interface", "vehicle_fmu.layout",
    "vehicle_fmu.kernel_build", "vehicle.h",
    # the instance's data: the road of its parameters (road_params.c), remade by each setup
    hooks={"OPEN(d, res, token, msg, n)": "vehicle_slot_open(d, msg, n)", "CLOSE(d)": "vehicle_slot_close(d)",
           "INIT(v, d)": "vehicle_init(v)", "SETUP(v, d, msg, n)": "vehicle_slot_setup(v, d, msg, n)",
           "RESET(v, d, msg, n)": "vehicle_reset(v, vehicle_slot_road(d), msg, n)",
           "INPUTS_SET(v, d)": "vehicle_beams_set(v)",
           "EVALUATE(v, d, msg, n)": "vehicle_evaluate(v, vehicle_slot_road(d), msg, n)",
           "ADVANCE(v, d, n, last, msg, len)": "vehicle_advance_span(v, vehicle_slot_road(d), n, last, msg, len)",
           "TIME(v)": "vehicle_time(v)", "STEP(v)": "vehicle_step(v)",
           "STATE_CHECK(v, d, msg, n)": "vehicle_state_check(v, msg, n)"})

# The joint for one design (issue 25): its modal basis in resources/ (mbej_fmu/basis_file.py), read by
# the model at instantiation, which also checks the instantiation token against the file's; the
# binaries are the same for every design (fmu_build/native_joint.py makes an FMU for another one).
JOINT = NativeModel(
    "mbej-native", "MbejJointNative", "MbejJointNative", "mbej_fmu.interface", "mbej_fmu.layout",
    "mbej_fmu.native_build", "joint.h",
    hooks={"OPEN(d, res, token, msg, n)": "joint_open(d, res, token, msg, n)", "CLOSE(d)": "joint_close(d)",
           "INIT(v, d)": "joint_init(v, d)", "STARTS(v, d)": "joint_starts(v, d)",
           "SET_CHECK(v, d, vr, x, msg, n)": "joint_set_check(v, d, vr, x, msg, n)",
           "SETUP(v, d, msg, n)": "joint_setup(v, d, msg, n)", "RESET(v, d, msg, n)": "joint_reset(v, d, msg, n)",
           "INPUTS_SET(v, d)": "joint_inputs_set(v, d)", "EVALUATE(v, d, msg, n)": "joint_evaluate(v, d, msg, n)",
           "ADVANCE(v, d, n, last, msg, len)": "joint_advance(v, d, n, last, msg, len)",
           "LAZY(v, d, groups, msg, n)": "joint_lazy(v, d, groups, msg, n)", "TIME(v)": "joint_time(v)", "STEP(v)": "joint_step(v)",
           "STATE_CHECK(v, d, msg, n)": "joint_state_check(v, d, msg, n)"},
    resources="fmu_build.native_joint:default_resources", flags=("OWN_TOKEN",))
MODELS = (VEHICLE, JOINT)


def fmi_headers():
    """The folder of the FMI 2.0 and 3.0 C headers fmpy ships (included from there, not copied)."""
    import fmpy
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file() or not (d / "fmi3Functions.h").is_file():
        raise RuntimeError(f"fmpy's FMI headers are not in {d}")
    return d


def _c_string(s):
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


_CAUSALITY = {"parameter": "p", "calculatedParameter": "c", "input": "i", "output": "o"}
_TYPE = {"Real": "R", "Boolean": "B", "Integer": "I"}


def config_header(model: NativeModel, token, build_id):
    """Text of the generated ``config.h``: the model's functions, token, build id, and the table of
    variables (value reference = row index) with their offset in the model's array."""
    iface = importlib.import_module(model.interface).INTERFACE
    lay = importlib.import_module(model.layout)
    lines = [f"/* generated by fmu_build/native_models.py from {model.interface.replace('.', '/')}.py: do not edit */",
             "#ifndef FMU_CONFIG_H", "#define FMU_CONFIG_H", "", f'#include "{model.header}"', "",
             f"#define MODEL_IDENTIFIER {_c_string(model.model_identifier)}",
             f"#define INSTANTIATION_TOKEN {_c_string(token)}", f"#define BUILD_ID {_c_string(build_id)}",
             f"#define MODEL_SIZE {lay.SIZE}"]
    lines += [f"#define MODEL_{k} {v}" for k, v in model.hooks.items()]
    lines += [f"#define MODEL_{flag} 1" for flag in model.flags]
    is_lazy = getattr(lay, "is_lazy", lambda source: False)
    published = parameters = 0
    rows = []
    for r in iface.rows:
        pub = par = -1
        if r.causality in ("output", "calculatedParameter"):
            pub, published = published, published + 1
        if r.causality == "parameter":
            par, parameters = parameters, parameters + 1
        start = 0.0 if r.start is None else float(r.start)
        rows.append(f"    {{{_c_string(r.name)}, '{_TYPE[r.type]}', '{_CAUSALITY[r.causality]}', "
                    f"{lay.offset_of(r.source)}, {pub}, {par}, {start!r}, {int(is_lazy(r.source))}}},")
    lines += [f"#define N_VARIABLES {len(iface.rows)}", f"#define N_PUBLISHED {published}",
              f"#define N_PARAMETERS {parameters}", "", "#ifdef FMU_CORE_VARIABLES",
              "static const Variable VARIABLES[N_VARIABLES] = {", *rows, "};", "#endif", "", "#endif", ""]
    return "\n".join(lines)


def _token(digest):
    return "{" + f"{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-{digest[20:32]}" + "}"


def _versions():
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("mbej-cosim")
    except PackageNotFoundError:
        return "0.1.0"


def generation_tool():
    return f"mbej-cosim {_versions()} (fmu_build.native_models)"


# ------------------------------------------------------------------------------------------ digest
def _resources_module(model):
    return importlib.import_module(model.resources.split(":")[0])


_DIGESTS = {}  # (model, platforms, compilers, the source tree's stamp) -> digest, in this process
_TREE = (HERE.parent / "vehicle_fmu", HERE.parent / "mbej_fmu", HERE.parent / "cosim_common", HERE)


def _tree_stamp():
    """(path, mtime, size) of every source file of the packages an FMU is made of: any edit on disk
    makes another stamp (~1 ms to take)."""
    out = []
    for top in _TREE:
        for folder, _, files in os.walk(top):
            for name in files:
                if name.endswith((".py", ".c", ".h")):
                    st = os.stat(os.path.join(folder, name))
                    out.append((folder, name, st.st_mtime_ns, st.st_size))
    return tuple(sorted(out))


def inputs_digest(model: NativeModel, built):
    """SHA-256 over everything the FMUs are made of: the model's C sources and generated header, the
    FMI layer and fmpy's FMI headers, this builder and the model-description generator, the interface
    table (through the config and model descriptions it gives), the flags, the compilers and the
    platforms built.  Once per process while no source file changes: a warm ``run`` asks four times
    (whether each native FMU is stale, before and at the build), 0.15-0.3 s each (the generated
    headers, the model descriptions, the joint's basis module with scipy)."""
    key = (model.name, json.dumps(sorted(built)), json.dumps(_compilers_text(built)), _tree_stamp())
    if key not in _DIGESTS:
        _DIGESTS[key] = _stored_digest(key) or _store_digest(key, _inputs_digest(model, built))
    return _DIGESTS[key]


def _digest_file(key):
    """Where the digest of ``key`` is kept between processes: the user's cache folder (the modal bases',
    `mbej_fmu.basis_cache.folder`; None when it is off), a file named by the key's hash, the key made of
    the source tree's stamp and fmpy's FMI headers' (a source edited, a new fmpy: another file)."""
    from mbej_fmu.basis_cache import folder
    top = folder()
    if top is None:
        return None
    heads = [(p.name, p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(fmi_headers().glob("fmi[23]*.h"))]
    name = hashlib.sha256(repr((FORMAT, key, heads)).encode()).hexdigest()[:32]
    return Path(top) / "native-digests" / f"{name}.txt"


def _stored_digest(key):
    """The digest a previous process computed for ``key`` (a warm ``run`` need not import the joint's
    basis module, with scipy, to know that its FMUs are fresh: 0.5-0.7 s), or None."""
    try:
        path = _digest_file(key)
        text = path.read_text().strip() if path is not None else ""
    except OSError:
        return None
    return text if len(text) == 64 and all(c in "0123456789abcdef" for c in text) else None


def _store_digest(key, digest):
    try:
        path = _digest_file(key)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            tmp.write_text(digest + "\n")
            os.replace(tmp, path)
            kept = sorted(path.parent.glob("*.txt"), key=lambda f: f.stat().st_mtime_ns)
            for old in kept[:-DIGESTS_KEPT]:   # one file per state of the sources: the most recent stay
                old.unlink(missing_ok=True)
    except OSError:
        pass   # no cache folder to write: computed again by the next process
    return digest


def _inputs_digest(model, built):
    from .model_description import native_model_description
    kb = importlib.import_module(model.build)
    iface = importlib.import_module(model.interface).INTERFACE
    h = hashlib.sha256()
    parts = [(p.name, p.read_bytes()) for p in (*CORE_SOURCES, *CORE_HEADERS, *BUILD_MODULES)]
    parts += [(f"fmpy/{p.name}", p.read_bytes()) for p in sorted(fmi_headers().glob("fmi[23]*.h"))]
    parts += kb.physics_inputs()
    if model.resources:
        parts += _resources_module(model).resource_inputs()
    parts.append(("config.h", config_header(model, "TOKEN", "BUILD").encode()))
    for v in (2, 3):
        parts.append((f"fmi{v}.xml", native_model_description(iface, v, model.model_name, model.model_identifier,
                                                              "TOKEN", generation_tool())))
    parts.append(("flags", " ".join(kb.CFLAGS + kb.LDFLAGS).encode()))
    parts.append(("platforms", json.dumps(sorted(built)).encode()))
    parts.append(("compilers", json.dumps(_compilers_text(built)).encode()))
    for name, data in parts:
        h.update(name.encode() + b"\0" + data + b"\0")
    return h.hexdigest()


# ------------------------------------------------------------------------------------------ binaries
def _compile_all(model, built, work, token, build_id, log):
    """Compile every platform in ``built`` (two at a time); returns {tuple: path of the binary}."""
    kb = importlib.import_module(model.build)
    inc = work / "include"
    inc.mkdir(parents=True, exist_ok=True)
    kb.write_generated_header(inc)
    (inc / "config.h").write_text(config_header(model, token, build_id))
    headers = fmi_headers()
    jobs = []
    for tup, cc in built.items():
        p = next(p for p in PLATFORMS if p.tuple == tup)
        out_dir = work / tup
        out_dir.mkdir(parents=True, exist_ok=True)
        out = out_dir / f"{model.model_identifier}{p.ext}"
        extra = [f"-I{NATIVE_DIR}", f"-I{headers}"]
        ld = None
        if p.ext == ".dll":
            ld = ["-shared"]   # no separate libm on Windows (the UCRT has it)
        elif p.ext == ".dylib":  # not the build folder as its install name
            ld = [*kb.LDFLAGS, f"-Wl,-install_name,@rpath/{model.model_identifier}{p.ext}"]
        cmd = kb.compile_command(cc, inc, (*kb.PHYSICS_SOURCES, *CORE_SOURCES), out, cflags=extra, ldflags=ld)
        jobs.append((tup, out, cmd))
    results, running = {}, []
    width = max(1, min(2, os.cpu_count() or 1))
    pending = list(jobs)
    while pending or running:
        while pending and len(running) < width:
            tup, out, cmd = pending.pop(0)
            if log is not None:
                log(f"compiling {model.model_identifier} for {tup}")
            running.append((tup, out, cmd, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                                            text=True)))
        tup, out, cmd, proc = running.pop(0)
        text, _ = proc.communicate()
        if proc.returncode != 0 or not out.is_file():
            for *_, other in running:
                other.kill()
                other.wait()  # no zombie, and nothing writes into the folder about to be removed
            raise RuntimeError(f"compiling {model.model_identifier} for {tup} failed ({proc.returncode}):\n"
                               f"{' '.join(map(str, cmd))}\n{text}")
        results[tup] = out
    return results


def _assemble(path, xml, files):
    """Write the FMU archive ``path``: modelDescription.xml and {archive name: file}."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        for name, src in sorted(files.items()):
            z.write(src, name)
    return tmp


def _fresh(dest, digest):
    stamp = dest.with_name(dest.name + ".sha256")
    try:
        return dest.is_file() and json.loads(stamp.read_text()).get("sha256") == digest
    except (OSError, ValueError, AttributeError):  # a damaged stamp: built again
        return False


def _stamped_platforms(dest):
    """The platforms the stamp of ``dest`` lists ([] if none can be read)."""
    try:
        return list(json.loads(dest.with_name(dest.name + ".sha256").read_text()).get("platforms", []))
    except (OSError, ValueError, AttributeError):
        return []


def native_fmu_paths(out_dir="fmus", model: NativeModel = VEHICLE):
    """Where `build_native_fmus` puts the FMUs: {name: Path}."""
    out_dir = Path(out_dir)
    return {model.name: out_dir / f"{model.name}.fmu", f"{model.name}-fmi3": out_dir / f"{model.name}-fmi3.fmu"}


def native_stale(out_dir="fmus", host_only=False, model: NativeModel = VEHICLE):
    """Whether `build_native_fmus` (with ``host_only``) would build: the FMUs missing or made of other
    inputs (FMUs made for every platform serve a host-only request too)."""
    dests = native_fmu_paths(out_dir, model).values()
    for h in ((True, False) if host_only else (False,)):
        built, _ = plan(host_only=h)
        if built:
            digest = inputs_digest(model, built)
            if all(_fresh(d, digest) for d in dests):
                return False
    return True


def build_native_fmus(out_dir="fmus", force=False, log=None, model: NativeModel = VEHICLE, host_only=False):
    """Build (or reuse) the native FMUs of ``model`` in ``out_dir``: for every platform this machine
    can build (zig for the others), or with ``host_only`` for its own (what a run needs; FMUs made
    for every platform are reused then too).

    Returns ``{"vehicle-native": Path (FMI 2.0), "vehicle-native-fmi3": Path (FMI 3.0)}``.  ``log``
    is called with a line before each step that takes time and with the platforms left out (no
    zig).  Raises RuntimeError if a compile fails or an FMU does not validate."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with build_lock(out_dir):  # a second build of this folder waits, then finds these FMUs fresh
        return _build_native_fmus(out_dir, force, log, model, host_only)


def _build_native_fmus(out_dir, force, log, model, host_only):
    dests = native_fmu_paths(out_dir, model)
    if not force and host_only and not native_stale(out_dir, host_only=True, model=model):
        return dests
    built, left = plan(host_only=host_only)
    if left and log is not None:
        log(f"{model.name}: left out {', '.join(f'{k} ({v})' for k, v in left.items())}")
    if not built:
        raise RuntimeError(f"no platform of {model.name} can be built here: {left}")
    digest = inputs_digest(model, built)
    if not force and all(_fresh(d, digest) for d in dests.values()):
        return dests
    if host_only and log is not None:
        others = sorted(set(_stamped_platforms(dests[model.name])) - {p.fmi2 for p in PLATFORMS if p.tuple in built})
        if others:  # FMUs for other machines too, made of other inputs (a source or a compiler changed)
            log(f"{model.name}: rebuilt for this platform only (the FMUs there also had {', '.join(others)}: "
                f"mbej-cosim build makes every platform)")
    from fmpy.validation import validate_fmu   # (here, not above: a fresh FMU needs neither)

    from .model_description import native_model_description
    token, build_id = _token(digest), digest[:16]
    iface = importlib.import_module(model.interface).INTERFACE
    with tempfile.TemporaryDirectory(prefix=f"mbej_native_{model.name}_") as tmp:
        work = Path(tmp)
        binaries = _compile_all(model, built, work, token, build_id, log)
        fmi2_files, fmi3_files = {}, {}
        if model.resources:
            module, function = model.resources.split(":")
            if log is not None:
                log(f"{model.name}: its resources (the default design's modal basis)")
            made = getattr(importlib.import_module(module), function)(work / "resources", token)
            for name, src in made.items():
                fmi2_files[f"resources/{name}"] = fmi3_files[f"resources/{name}"] = src
        darwin = [binaries[p.tuple] for p in PLATFORMS if p.fmi2 == "darwin64" and p.tuple in binaries]
        for p in PLATFORMS:
            if p.tuple not in binaries:
                continue
            fmi3_files[f"binaries/{p.tuple}/{model.model_identifier}{p.ext}"] = binaries[p.tuple]
            if p.fmi2 and p.fmi2 != "darwin64":
                fmi2_files[f"binaries/{p.fmi2}/{model.model_identifier}{p.ext}"] = binaries[p.tuple]
        if len(darwin) == 2:
            fmi2_files[f"binaries/darwin64/{model.model_identifier}.dylib"] = universal_macho(
                darwin, work / f"{model.model_identifier}.universal.dylib")
        tool = generation_tool()
        temps = {}
        for key, version, files in ((model.name, 2, fmi2_files), (f"{model.name}-fmi3", 3, fmi3_files)):
            xml = native_model_description(iface, version, model.model_name, model.model_identifier, token, tool)
            temps[key] = tmp_fmu = _assemble(dests[key], xml, files)
            problems = validate_fmu(str(tmp_fmu))
            if problems:
                for t in temps.values():
                    t.unlink(missing_ok=True)
                raise RuntimeError(f"{dests[key].name} does not validate:\n" + "\n".join(problems))
        for key, tmp_fmu in temps.items():
            os.replace(tmp_fmu, dests[key])
            stamp = {"sha256": digest, "format": FORMAT, "build_id": build_id, "token": token,
                     "platforms": sorted({f.split("/")[1] for f in (fmi2_files if key == model.name else fmi3_files)
                                          if f.startswith("binaries/")}),
                     "left_out": left, "compilers": _compilers_text(built)}
            path = dests[key].with_name(dests[key].name + ".sha256")
            tmp_stamp = path.with_name(f".{path.name}.{os.getpid()}.tmp")  # whole or not at all
            tmp_stamp.write_text(json.dumps(stamp, indent=1) + "\n")
            os.replace(tmp_stamp, path)
    return dests


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(prog="python -m fmu_build.native_models", description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out-dir", default="fmus")
    ap.add_argument("-f", "--force", action="store_true", help="rebuild even if up to date")
    args = ap.parse_args(argv)
    for k, v in build_native_fmus(args.out_dir, args.force, log=print).items():
        print(k, v)


if __name__ == "__main__":
    main()
