"""The platforms a native FMU is built for and the compilers that build them: the host's C compiler
for its own platform, zig (the ``ziglang`` wheel) for the others, and the universal Mach-O that joins
the two macOS slices (`fmu_build.native_models` builds with them)."""
from __future__ import annotations

import struct
import sys
from dataclasses import dataclass
from pathlib import Path

from cosim_common.ckernel import tool_version


@dataclass(frozen=True)
class Platform:
    """One binary: its FMI 3.0 platform tuple, its FMI 2.0 folder (None: not in the FMI 2.0 FMU;
    the two macOS slices go into ``darwin64`` together) and zig's target for it."""

    tuple: str
    fmi2: str | None
    zig_target: str
    ext: str


PLATFORMS = (
    Platform("x86_64-linux", "linux64", "x86_64-linux-gnu.2.17", ".so"),
    Platform("aarch64-linux", None, "aarch64-linux-gnu.2.17", ".so"),
    Platform("x86_64-windows", "win64", "x86_64-windows-gnu", ".dll"),
    Platform("x86_64-darwin", "darwin64", "x86_64-macos", ".dylib"),
    Platform("aarch64-darwin", "darwin64", "aarch64-macos", ".dylib"),
)


def zig_command():
    """``[python, -m, ziglang]`` if the ziglang wheel is importable, else None."""
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "ziglang"]


def plan(cc=None, host_only=False):
    """Which platforms can be built here and with what: ``({tuple: compiler command}, {tuple: why not})``;
    ``host_only``: this machine's platform alone (what a run needs; `mbej-cosim build` makes them all)."""
    from cosim_common.ckernel import compiler_command
    cc = compiler_command(cc)
    zig = zig_command()
    host = _host_tuple()
    built, left = {}, {}
    for p in PLATFORMS:
        if host_only and p.tuple != host:
            continue
        if p.tuple == host and cc is not None:
            built[p.tuple] = list(cc)
        elif zig is not None:
            built[p.tuple] = [*zig, "cc", "-target", p.zig_target]
        else:
            left[p.tuple] = "no zig (pip install ziglang, the 'native' extra)" if p.tuple != host else "no C compiler"
    return built, left


def _host_tuple():
    import fmpy
    return fmpy.platform_tuple


def _compilers_text(built):
    """What compiled (for the stamp): the system compiler's and zig's version lines."""
    seen = {}
    for cmd in built.values():
        key = tuple(cmd[:3]) if "ziglang" in cmd else tuple(cmd)  # zig's interpreter and module; the compiler's words
        if key not in seen:
            seen[key] = tool_version((*key, "version") if "ziglang" in key else (*key, "--version"))
    return sorted(f"{' '.join(Path(k[0]).name if i == 0 else k[i] for i in range(len(k)))}: {v}"
                  for k, v in seen.items())


def universal_macho(slices, dest):
    """Write the fat (universal) Mach-O of the thin 64-bit slices ``slices`` to ``dest`` (what
    ``lipo -create`` writes: a big-endian fat header, each slice at a 2^14-aligned offset)."""
    datas = [Path(s).read_bytes() for s in slices]
    align = 14
    header = struct.pack(">II", 0xCAFEBABE, len(datas))
    offset = len(header) + 20 * len(datas)
    archs, body = [], []
    for data in datas:
        if data[:4] != b"\xcf\xfa\xed\xfe":
            raise ValueError("not a thin 64-bit little-endian Mach-O")
        cputype, cpusubtype = struct.unpack("<iI", data[4:12])
        offset = (offset + (1 << align) - 1) // (1 << align) * (1 << align)
        archs.append(struct.pack(">iIIII", cputype, cpusubtype & 0x00FFFFFF, offset, len(data), align))
        body.append((offset, data))
        offset += len(data)
    out = bytearray(header + b"".join(archs))
    for off, data in body:
        out += b"\0" * (off - len(out)) + data
    Path(dest).write_bytes(bytes(out))
    return Path(dest)
