"""pmath on other platforms (see tests/test_pmath.py): the same driver cross-compiled with zig for
Windows (run under wine) and for aarch64 Linux (run under qemu-user), on ~20 000 inputs: results
bit-identical to the Linux x86_64 build's; the macOS builds compile.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pmath_helpers import (DRIVER, FLAGS, FUNCTIONS, NAN_INPUTS, PMATH, PMATH_DIR, SEED, SPECIAL,
                           _assert_bit_identical, _bits, _cc, _doubles, _hex_lines, _inputs, pm)  # noqa: F401  (pm: a fixture)

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="built and compared on Linux")


# ---------------------------------------------------------------------------------------------------
# the same driver on other platforms: bit-identical results

@pytest.fixture(scope="module")
def cross_inputs(tmp_path_factory):
    """~20 000 inputs (every function: its ranges sampled, its special values, NaNs) in a file, and
    the Linux x86_64 build's results: ``(path, names, x, linux_lines)``."""
    if _cc() is None:
        pytest.skip("no C compiler (cc or gcc)")
    rng = np.random.default_rng(SEED + 1)
    names, xs = [], []
    for name in FUNCTIONS:
        per = list(_inputs(name).values())
        for x in per:
            take = x if x.size <= 200 else rng.choice(x, 3600 // len(per), replace=False)
            xs.append(take)
            names += [name] * take.size
        special = np.array([v for v, _ in SPECIAL[name]] + [0.0], dtype=np.float64)
        special = np.concatenate([special, _doubles(np.array(NAN_INPUTS, dtype=np.uint64))])
        xs.append(special)
        names += [name] * special.size
    x = np.concatenate(xs)
    d = tmp_path_factory.mktemp("pmath_cross")
    path = d / "inputs.txt"
    path.write_text("".join(f"{n} {h}\n" for n, h in zip(names, _hex_lines(_bits(x)))))
    exe = d / "pmath_driver"
    subprocess.run([_cc(), *FLAGS, "-I", str(PMATH_DIR), "-o", str(exe), *map(str, PMATH), str(DRIVER), "-lm"],
                   check=True, capture_output=True, text=True)
    out = d / "linux_x86_64.txt"
    subprocess.run([str(exe), str(path), str(out)], check=True, capture_output=True, text=True, timeout=60)
    return path, names, x, out.read_text().splitlines()


@pytest.fixture(scope="module")
def libm_linux(cross_inputs, tmp_path_factory):
    """The same inputs through glibc's functions (the driver built with -DPMD_USE_LIBM): what the
    other platforms' C libraries are compared with, to show what pmath is for."""
    path = cross_inputs[0]
    d = tmp_path_factory.mktemp("libm")
    exe, out = d / "libm_driver", d / "libm_linux_x86_64.txt"
    subprocess.run([_cc(), *FLAGS, "-DPMD_USE_LIBM", "-I", str(PMATH_DIR), "-o", str(exe), str(DRIVER), "-lm"],
                   check=True, capture_output=True, text=True)
    subprocess.run([str(exe), str(path), str(out)], check=True, capture_output=True, text=True, timeout=60)
    return out.read_text().splitlines()


def _libm_differences(platform, lines, reference, names):
    """How many results of a platform's C library differ from glibc's, per function (printed only:
    it depends on the C library the platform has, here wine's own ucrtbase and glibc for aarch64)."""
    counts = {}
    for a, b, n in zip(lines, reference, names):
        if a != b:
            counts[n] = counts.get(n, 0) + 1
    print(f"{platform}, its C library's functions instead: {sum(counts.values())} of {len(reference)} results "
          f"differ from glibc x86_64's ({', '.join(f'{k} {v}' for k, v in sorted(counts.items())) or 'none'})")


def test_the_linux_program_gives_the_library_s_bits(pm, cross_inputs):
    """The driver as a program (the one cross-compiled below) and as the library tested above: the
    same bits (the reference of the cross-platform comparisons is what was checked against glibc)."""
    path, names, x, linux = cross_inputs
    assert len(x) >= 20_000
    lib = []
    for name in FUNCTIONS:
        idx = [i for i, n in enumerate(names) if n == name]
        lib.append((idx, _hex_lines(_bits(pm(name, x[idx])))))
    ref = [""] * len(x)
    for idx, lines in lib:
        for i, h in zip(idx, lines):
            ref[i] = h
    _assert_bit_identical("Linux program", linux, ref, names, x)


def _zig():
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "ziglang"]


def _zig_build(target, exe, *extra, libm=False):
    sources = [str(DRIVER)] if libm else [*map(str, PMATH), str(DRIVER)]
    subprocess.run([*_zig(), "cc", "-target", target, *FLAGS, *(["-DPMD_USE_LIBM"] if libm else []),
                    "-I", str(PMATH_DIR), "-o", str(exe), *extra, *sources],
                   check=True, capture_output=True, text=True, timeout=900)


def _wine():
    return shutil.which("wine") or shutil.which("wine64") or next(
        (p for p in ("/usr/lib/wine/wine64",) if Path(p).is_file()), None)


@pytest.mark.slow  # zig's first build of a target's C runtime, and wine's Windows environment (~10 s)
@pytest.mark.skipif(_wine() is None, reason="wine is not installed (apt-get install wine64)")
def test_windows_build_under_wine_is_bit_identical_to_linux(cross_inputs, libm_linux, tmp_path):
    """pmath's results on Windows (zig's x86_64-windows-gnu, under wine) to the bit Linux's; the
    Windows C library's own functions, for comparison, printed."""
    if _zig() is None:
        pytest.skip("no zig (pip install ziglang) to cross-compile")
    path, names, x, linux = cross_inputs
    env = {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(tmp_path / "wine")}
    results = {}
    for libm in (False, True):
        exe = tmp_path / ("libm_driver.exe" if libm else "pmath_driver.exe")
        _zig_build("x86_64-windows-gnu", exe, libm=libm)
        out = tmp_path / f"windows_x86_64_{int(libm)}.txt"
        run = subprocess.run([_wine(), str(exe), str(path), str(out)], capture_output=True, text=True,
                             timeout=600, env=env)
        assert run.returncode == 0, run.stderr[-3000:]
        results[libm] = out.read_text().splitlines()
    _assert_bit_identical("Windows x86_64 (wine)", results[False], linux, names, x)
    print(f"\nWindows x86_64 under wine: pmath's {len(linux)} results bit-identical to Linux x86_64's")
    _libm_differences("Windows x86_64 under wine", results[True], libm_linux, names)


def _qemu():
    q = shutil.which("qemu-aarch64") or shutil.which("qemu-aarch64-static")
    return q if q and Path("/usr/aarch64-linux-gnu/lib").is_dir() else None


@pytest.mark.slow  # zig's first build of a target's C runtime
@pytest.mark.skipif(_qemu() is None, reason="no qemu-aarch64 with /usr/aarch64-linux-gnu "
                                            "(apt-get install qemu-user libc6-arm64-cross)")
def test_aarch64_linux_build_under_qemu_is_bit_identical_to_linux(cross_inputs, libm_linux, tmp_path):
    """pmath's results on aarch64 Linux (zig's aarch64-linux-gnu.2.17, under qemu-user) to the bit
    x86_64's; aarch64 glibc's own functions, for comparison, printed."""
    if _zig() is None:
        pytest.skip("no zig (pip install ziglang) to cross-compile")
    path, names, x, linux = cross_inputs
    results = {}
    for libm in (False, True):
        exe = tmp_path / ("libm_driver_aarch64" if libm else "pmath_driver_aarch64")
        _zig_build("aarch64-linux-gnu.2.17", exe, "-lm", libm=libm)
        out = tmp_path / f"linux_aarch64_{int(libm)}.txt"
        run = subprocess.run([_qemu(), "-L", "/usr/aarch64-linux-gnu", str(exe), str(path), str(out)],
                             capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-3000:]
        results[libm] = out.read_text().splitlines()
    _assert_bit_identical("Linux aarch64 (qemu)", results[False], linux, names, x)
    print(f"\nLinux aarch64 under qemu: pmath's {len(linux)} results bit-identical to Linux x86_64's")
    _libm_differences("Linux aarch64 under qemu", results[True], libm_linux, names)


@pytest.mark.slow  # zig's first build for a target
@pytest.mark.parametrize("target", ["x86_64-macos", "aarch64-macos"])
def test_macos_builds_compile_cleanly(target, tmp_path):
    """The macOS targets cannot be run here: pmath compiles for them with the FMUs' flags, warning-free."""
    if _zig() is None:
        pytest.skip("no zig (pip install ziglang) to cross-compile")
    for part in PMATH:
        subprocess.run([*_zig(), "cc", "-target", target, *FLAGS, "-Wall", "-Wextra", "-Werror", "-c",
                        "-o", str(tmp_path / f"{part.stem}.o"), str(part)], check=True, capture_output=True, text=True,
                       timeout=900)



