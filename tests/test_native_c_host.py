"""The native vehicle FMUs without Python: in a plain C host, their binaries for every platform.

``tests/c_host/native_host.c`` (compiled here) runs the FMI 2.0 vehicle alone in a process started
with an empty environment (``env -i``): no Python is mapped (``/proc/self/maps`` read from inside
the host before and after), and the outputs equal fmpy's run of the same FMU to the bit (the same
binary, the same calls).  The Linux binaries need only libc and libm (``readelf -d``).  The Windows
and macOS binaries export every function of fmpy's ``fmi2Functions.h`` and ``fmi3Functions.h``,
read from their export tables with pefile and lief (the macOS FMI 2.0 one is a universal binary:
both slices are read); where wine is installed, the same C host cross-compiled with zig for
Windows runs the win64 DLL and its peak force equals the Linux one to 1e-12 relative (another libm,
the UCRT's, rounds its sin/asin within an ulp; measured 1.2e-15 apart).  A rough road (issue 28), which
the FMU generates from its parameters, gives the Linux bits on Windows (wine) and aarch64 Linux (qemu).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmpy import read_model_description, simulate_fmu

HERE = Path(__file__).resolve().parent
STOP, STEP = 0.5676, 2e-4  # the default crossing, in steps of 4 internal steps [s]
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the C host is built for Linux")


def _required(header):
    """The functions an FMU must export: every ``FMI<n>_Export ... fmi<n>Xxx;`` of fmpy's header."""
    from fmu_build.native_models import fmi_headers
    text = (fmi_headers() / header).read_text()
    return set(re.findall(r"^\s*FMI[23]_Export\s+\w+\s+(fmi[23]\w+)\s*;", text, re.M))


def _unzip(fmus, out):
    dirs = {}
    for key in ("fmi2", "fmi3"):
        with zipfile.ZipFile(fmus[key]) as z:
            z.extractall(out / key)
        dirs[key] = out / key
    return dirs


@pytest.fixture(scope="module")
def unzipped(native_fmus, tmp_path_factory):
    return _unzip(native_fmus, tmp_path_factory.mktemp("native_bin"))


@pytest.fixture(scope="module", params=["vehicle", "joint"])
def binaries(request, tmp_path_factory):
    """Either native model's FMUs unzipped, with their stamp: (folders, fmus)."""
    fmus = request.getfixturevalue("native_fmus" if request.param == "vehicle" else "native_joint")
    return _unzip(fmus, tmp_path_factory.mktemp(f"native_bin_{request.param}")), fmus


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("native_host") / "native_host"
    subprocess.run([cc, "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HERE / "c_host" / "native_host.c"),
                    "-ldl"], check=True, capture_output=True, text=True)
    return exe


def _vr(path):
    md = read_model_description(str(path))
    return md, {v.name: v.valueReference for v in md.modelVariables}


def _numbers(stdout):
    return {m[1]: float(m[2]) for m in re.finditer(r"^(\w+) ([-+.\deE]+)$", stdout, re.M)}


def _run(cmd, env=None):
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    return run


RECORD = ["F_RL", "F_FL", "F_RL_3", "y_w_RL", "acc_w_FL", "z_rear"]


@pytest.mark.slow  # a C compiler, a host in a subprocess
def test_c_host_without_python_runs_the_vehicle_as_fmpy_does(host, native_fmus, unzipped, tmp_path):
    md, vr = _vr(native_fmus["fmi2"])
    lib = unzipped["fmi2"] / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    needed = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    assert set(re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", needed)) == {"libc.so.6", "libm.so.6"}
    out = tmp_path / "c.txt"
    run = _run(["env", "-i", str(host), str(lib), md.guid, "", repr(STOP), repr(STEP), str(out), "--",
                *[str(vr[n]) for n in RECORD]], env={})
    assert "libpython_mapped_before 0" in run.stdout and "libpython_mapped 0" in run.stdout, run.stdout
    c = np.loadtxt(out)
    ref = simulate_fmu(str(native_fmus["fmi2"]), stop_time=STOP, output_interval=STEP, output=RECORD)
    assert c.shape == (len(ref), 1 + len(RECORD))
    for k, name in enumerate(RECORD):
        np.testing.assert_array_equal(c[:, 1 + k], ref[name], err_msg=name)
    assert c[:, 1].max() > 1.1 * c[0, 1]  # the rear tires felt the joint
    print(f"\nC host, env -i, no libpython: {len(c)} points equal to fmpy's; peak F_RL {c[:, 1].max():.6f} N")


def test_linux_binaries_link_only_libc_and_libm(binaries):
    unzipped, _ = binaries
    elftools = pytest.importorskip("lief")
    for folder in ("x86_64-linux", "aarch64-linux"):
        lib = next((unzipped["fmi3"] / "binaries" / folder).glob("*.so"), None)
        if lib is None:
            pytest.skip(f"no {folder} binary (built without zig)")
        elf = elftools.ELF.parse(str(lib))
        assert set(elf.libraries) == {"libc.so.6", "libm.so.6"}, (folder, elf.libraries)
        exported = {s.name for s in elf.exported_functions}
        assert _required("fmi2Functions.h") | _required("fmi3Functions.h") <= exported, folder


def test_windows_binary_exports_every_fmi_function(binaries):
    unzipped, native_fmus = binaries
    pefile = pytest.importorskip("pefile")
    if "x86_64-windows" not in native_fmus["stamp"]["platforms"]:
        pytest.skip(f"no Windows binary: {native_fmus['stamp']['left_out']}")
    need = _required("fmi2Functions.h") | _required("fmi3Functions.h")
    assert len(_required("fmi2Functions.h")) >= 35 and len(_required("fmi3Functions.h")) >= 70
    for path in (unzipped["fmi2"] / "binaries" / "win64", unzipped["fmi3"] / "binaries" / "x86_64-windows"):
        pe = pefile.PE(str(next(path.glob("*.dll"))))
        names = {e.name.decode() for e in pe.DIRECTORY_ENTRY_EXPORT.symbols if e.name}
        assert need <= names, sorted(need - names)
        imports = {i.dll.decode().lower() for i in pe.DIRECTORY_ENTRY_IMPORT}
        # the C runtime (UCRT: math, heap, stdio, strings) and the kernel, nothing else
        assert all(d.startswith("api-ms-win-crt-") or d == "kernel32.dll" for d in imports), imports


def test_macos_binaries_export_every_fmi_function(binaries):
    unzipped, native_fmus = binaries
    lief = pytest.importorskip("lief")
    lief.logging.disable()
    if "aarch64-darwin" not in native_fmus["stamp"]["platforms"]:
        pytest.skip(f"no macOS binaries: {native_fmus['stamp']['left_out']}")
    need = {"_" + n for n in _required("fmi2Functions.h") | _required("fmi3Functions.h")}  # Mach-O's leading _
    universal = lief.MachO.parse(str(next((unzipped["fmi2"] / "binaries" / "darwin64").glob("*.dylib"))))
    slices = {str(b.header.cpu_type).split(".")[-1]: b for b in universal}
    assert set(slices) == {"X86_64", "ARM64"}, slices   # FMI 2.0's darwin64: both Macs in one binary
    for folder in ("x86_64-darwin", "aarch64-darwin"):
        slices[folder] = lief.MachO.parse(str(next((unzipped["fmi3"] / "binaries" / folder).glob("*.dylib")))).at(0)
    for name, b in slices.items():
        exported = {s.name for s in b.exported_functions}
        assert need <= exported, (name, sorted(need - exported)[:5])
        libs = [lib.name for lib in b.libraries]
        assert libs[1:] == ["/usr/lib/libSystem.B.dylib"], (name, libs)
        assert b.libraries[0].name.startswith("@rpath/"), b.libraries[0].name   # its own id, not a build folder


def _wine():  # Debian's wine64 installs its binary off PATH
    return shutil.which("wine") or shutil.which("wine64") or next(
        (p for p in ("/usr/lib/wine/wine64",) if Path(p).is_file()), None)


@pytest.mark.slow  # wine starts a Windows environment (~1 s, 10 s the first time)
@pytest.mark.skipif(_wine() is None, reason="wine is not installed (apt-get install wine64): the win64 DLL is only "
                                            "checked by its export table")
def test_win64_dll_runs_in_a_windows_c_host_under_wine(host, native_fmus, unzipped, tmp_path):
    from fmu_build.platforms import zig_command
    zig = zig_command()
    if zig is None:
        pytest.skip("no zig (the ziglang wheel) to cross-compile the Windows host")
    exe = tmp_path / "native_host.exe"
    _run([*zig, "cc", "-target", "x86_64-windows-gnu", "-O2", "-o", str(exe), str(HERE / "c_host" / "native_host.c")])
    md, vr = _vr(native_fmus["fmi2"])
    dll = unzipped["fmi2"] / "binaries" / "win64" / f"{md.coSimulation.modelIdentifier}.dll"
    env = dict(os.environ, WINEDEBUG="-all")
    win = _numbers(_run([_wine(), str(exe), str(dll), md.guid, "", repr(STOP), repr(STEP), str(tmp_path / "w.txt"),
                         "--", str(vr["F_RL"])], env=env).stdout)
    so = unzipped["fmi2"] / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    lin = _numbers(_run([str(host), str(so), md.guid, "", repr(STOP), repr(STEP), str(tmp_path / "l.txt"), "--",
                         str(vr["F_RL"])]).stdout)
    key = f"peak_{vr['F_RL']}"
    assert win["steps"] == lin["steps"] == round(STOP / STEP)
    assert win[key] == lin[key]   # the same bits (issue 29.5: the model's asin is pmath's, not the C library's)
    w, l_ = np.loadtxt(tmp_path / "w.txt", ndmin=2), np.loadtxt(tmp_path / "l.txt", ndmin=2)
    assert w.shape == l_.shape and w.shape[0] > 100
    np.testing.assert_array_equal(w, l_)   # every point of the history (%.17g: the double's exact value)
    print(f"\nwin64 DLL under wine: peak F_RL {win[key]!r} N, Linux {lin[key]!r} N "
          f"({abs(win[key] / lin[key] - 1):.1e} apart)")


def _qemu():
    return shutil.which("qemu-aarch64") if Path("/usr/aarch64-linux-gnu").is_dir() else None


@pytest.mark.slow  # wine and qemu, as above
@pytest.mark.parametrize("platform", ["win64", "aarch64-linux"])
def test_other_platforms_generate_a_rough_road_as_the_linux_binary_does(host, native_fmus, unzipped, tmp_path,
                                                                        platform):
    """Issue 28: the native vehicle makes its road profile from its parameters (class B, seed 4) with
    ``cosim_common/c/road.c`` on pmath's exp, log and cos: the win64 DLL (under wine, the UCRT's libm)
    and the aarch64 binary (under qemu-user) drive the same road as the x86_64 Linux binary, every
    point of the history to the bit."""
    from fmu_build.platforms import zig_command
    runner = _wine() if platform == "win64" else _qemu()
    if runner is None:
        pytest.skip("needs wine64" if platform == "win64" else "needs qemu-user and libc6-arm64-cross")
    zig = zig_command()
    if zig is None:
        pytest.skip("no zig (the ziglang wheel) to cross-compile the host")
    md, vr = _vr(native_fmus["fmi2"])
    ident = md.coSimulation.modelIdentifier
    if platform == "win64":
        exe, lib = tmp_path / "native_host.exe", unzipped["fmi2"] / "binaries" / "win64" / f"{ident}.dll"
        _run([*zig, "cc", "-target", "x86_64-windows-gnu", "-O2", "-o", str(exe), str(HERE / "c_host" / "native_host.c")])
        cmd = [runner, str(exe), str(lib)]
    else:   # the FMI 3.0 FMU's aarch64 library exports the fmi2 functions too
        exe, lib = tmp_path / "native_host_arm64", unzipped["fmi3"] / "binaries" / "aarch64-linux" / f"{ident}.so"
        _run([*zig, "cc", "-target", "aarch64-linux-gnu.2.17", "-O2", "-o", str(exe),
              str(HERE / "c_host" / "native_host.c"), "-ldl"])
        cmd = [runner, "-L", "/usr/aarch64-linux-gnu", str(exe), str(lib)]
    road = [f"r{vr['z_start']}=-6", f"r{vr['road_length_before']}=6", f"i{vr['road_class']}=2", f"i{vr['road_seed']}=4"]
    outs = [str(vr[n]) for n in ("F_RL", "F_FL", "y_C")]
    args = [md.guid, "", repr(STOP), repr(STEP)]
    _run([*cmd, *args, str(tmp_path / "o.txt"), "0", *road, "--", *outs], env=dict(os.environ, WINEDEBUG="-all"))
    so = str(unzipped["fmi2"] / "binaries" / "linux64" / f"{ident}.so")
    _run([str(host), so, *args, str(tmp_path / "l.txt"), "0", *road, "--", *outs])
    _run([str(host), so, *args, str(tmp_path / "f.txt"), "0", f"r{vr['z_start']}=-6", "--", *outs])   # flat
    o, l_, f = (np.loadtxt(tmp_path / n, ndmin=2) for n in ("o.txt", "l.txt", "f.txt"))
    assert o.shape == l_.shape == f.shape and o.shape[0] > 100
    np.testing.assert_array_equal(o, l_)
    rel = np.abs(l_[:, 2] - f[:, 2]).max() / f[0, 2]
    assert rel > 0.01, rel   # the front tire felt the road before the joint
    print(f"\nclass B road, {platform} = x86_64 Linux to the bit over {len(o)} points; F_FL off flat by {rel:.1%}")


@pytest.mark.slow  # valgrind runs the host ~50x slower
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("road", ["flat", "class B"])
def test_native_fmu_in_the_c_host_is_valgrind_clean(host, native_fmus, unzipped, tmp_path, road):
    """Instantiate, initialise, 250 steps, 20 state restores with exchanges, terminate, free: no invalid
    access, no uninitialised value used, nothing leaked (valgrind's memcheck, errors fail the run); on
    a rough road too (the profile the instance generates and frees, issue 28)."""
    md, vr = _vr(native_fmus["fmi2"])
    lib = unzipped["fmi2"] / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    ins = [str(vr[f"{q}_{w}_{i}"]) for q in ("y_beam", "v_beam") for w in ("FL", "FR", "RL", "RR") for i in range(1, 6)]
    if road != "flat":
        ins += [f"r{vr['z_start']}=-6", f"r{vr['road_length_before']}=6", f"i{vr['road_class']}=2"]
    run = subprocess.run(["valgrind", "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=definite",
                          "-q", str(host), str(lib), md.guid, "", "0.05", repr(STEP), str(tmp_path / "v.txt"), "20",
                          *ins, "--", str(vr["F_RL"])], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "step_us" in run.stdout
