"""The native joint FMUs in other hosts (issue 25), and their bits on other platforms (issue 29.5).

Tolerances.  The C master (``tests/c_host/pair_host.c``) couples the FMUs as libcosim couples them
(fixed step, plain Jacobi, the same calls in the same order), so their peaks agree to round-off: 1e-9,
the issue's bound (measured 6e-15).  The joint alone, driven by exact forces, gives the same bits on
every platform (its elementary functions are ours, ``cosim_common/c/pmath.h``), and so does the coupled
crossing (the vehicle's asin is pmath's too): the histories of the tire force and the deflection recorded
by the C master on x86_64 Windows (wine) and aarch64 Linux (qemu) have the bits of x86_64 Linux's.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from fmu_build.native_joint import design_fmu

HERE = Path(__file__).resolve().parent
WHEELS = ("FL", "FR", "RL", "RR")

# ------------------------------------------------------------------------------------------ no Python
@pytest.fixture(scope="module")
def native_archive(native_joint, tmp_path_factory):
    """``export-ssp`` of the short crossing of tests/test_ssp_hosts.py (gap 80 mm, 90 km/h, d_in 0.6 m,
    d_out 0.8 m: both axles cross, 1 396 steps), both FMUs native (the default), unpacked:
    (archive, scenario, {role: (model description, unpacked folder)})."""
    from master.cli import main, make_parser, scenario_input
    work = tmp_path_factory.mktemp("native_ssp")
    toml = work / "run.toml"
    toml.write_text("[run]\nd_in = 0.6\nd_out = 0.8\n")
    args = ["--scenario", str(toml), "--gap", "80", "--speed", "90"]
    sc = scenario_input(make_parser().parse_args(["run", *args])).build()
    archive = work / "native.ssp"
    assert main(["export-ssp", "--out", str(archive), *args, "--fmu-dir", str(native_joint["fmi2"].parent)]) == 0
    fmus = {}
    with zipfile.ZipFile(archive) as z:
        for name in z.namelist():
            if name.endswith(".fmu"):
                path = work / Path(name).name
                path.write_bytes(z.read(name))
                md = read_model_description(str(path))
                role = "vehicle" if md.coSimulation.modelIdentifier == "MbejVehicleNative" else "mbej"
                fmus[role] = (md, Path(extract(str(path), str(work / path.stem))))
    assert set(fmus) == {"vehicle", "mbej"} and fmus["mbej"][0].coSimulation.modelIdentifier == "MbejJointNative"
    return archive, sc, fmus


def _setup_file(sc, fmus, path):
    """The C master's SETUP file (tests/c_host/pair_host.c): the scenario's parameters, the couplings, the
    recorded F_RL and y_mon_1; returns the value references recorded."""
    from master.ssp.common import component_parameters, coupling_connections
    index = {"vehicle": 0, "mbej": 1}
    vr = {c: {v.name: v for v in md.modelVariables} for c, (md, _) in fmus.items()}
    lines = []
    for c, params in component_parameters(sc, dt=sc.internal_step_within(2e-4)).items():
        for name, value in params.items():
            v = vr[c][name]
            lines.append(f"{ {'Real': 'p', 'Float64': 'p', 'Integer': 'i', 'Int32': 'i', 'Boolean': 'b'}[v.type]} {index[c]} {v.valueReference} "
                         f"{float(value)!r}")
    for a, na, b, nb in coupling_connections():
        lines.append(f"c {index[a]} {vr[a][na].valueReference} {index[b]} {vr[b][nb].valueReference}")
    rec = vr["vehicle"]["F_RL"].valueReference, vr["mbej"]["y_mon_1"].valueReference
    lines += [f"r 0 {rec[0]}", f"r 1 {rec[1]}"]
    path.write_text("\n".join(lines) + "\n")
    return rec


def _host_args(fmus, platform, ext, uri):
    out = []
    for role in ("vehicle", "mbej"):
        md, folder = fmus[role]
        out += [str(folder / "binaries" / platform / f"{md.coSimulation.modelIdentifier}{ext}"), md.guid,
                uri(folder / "resources")]
    return out


def _values(stdout):
    """The C master's lines as {key: number} ("bits_*" hashes as their text)."""
    return {k: v if k.startswith("bits_") else float(v)
            for k, v in (line.split() for line in stdout.splitlines() if line.strip())}


@pytest.fixture(scope="module")
def libcosim_native(native_archive):
    from master import ssp
    return ssp.run_libcosim(native_archive[0])


@pytest.fixture(scope="module")
def linux_crossing(native_archive, tmp_path_factory):
    """The C master (built here) on the archive's x86_64 Linux binaries under ``env -i``: (its output as
    `_values`, the recorded value references)."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    tmp = tmp_path_factory.mktemp("pair_linux")
    exe = tmp / "pair_host"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(exe),
                    str(HERE / "c_host" / "pair_host.c"), "-ldl"], check=True, capture_output=True, text=True)
    archive, sc, fmus = native_archive
    rec = _setup_file(sc, fmus, tmp / "setup.txt")
    run = subprocess.run(["env", "-i", str(exe), *_host_args(fmus, "linux64", ".so", lambda p: p.as_uri()),
                          str(tmp / "setup.txt"), repr(sc.stop_time), "0.0002"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    return _values(run.stdout), rec


def _bits(out):
    """The history hashes in the order the master printed them (the recorded outputs' order)."""
    return [v for k, v in out.items() if k.startswith("bits_")]


@pytest.mark.slow  # compiles a C master, runs libcosim
def test_the_whole_crossing_runs_with_no_python_in_the_process(linux_crossing, libcosim_native):
    """Both native FMUs of the exported archive coupled by a small C master under ``env -i``: no
    libpython mapped, and the peak tire force and CB1 deflection of libcosim's run of the same archive
    (the same scheme: fixed step, plain Jacobi) to 1e-9 (measured: 6e-15)."""
    out, rec = linux_crossing
    assert out["libpython_mapped"] == 0 and out["steps"] == len(libcosim_native.t)
    F, y = libcosim_native.values["vehicle.F_RL"], libcosim_native.values["mbej.y_mon_1"]
    assert abs(out[f"max_0_{rec[0]}"] / F.max() - 1) <= 1e-9
    assert abs(out[f"min_1_{rec[1]}"] / y.min() - 1) <= 1e-9
    print(f"\nC master, no Python: peak F_RL {out[f'max_0_{rec[0]}']:.9g} N (libcosim {F.max():.9g}), CB1 "
          f"{-out[f'min_1_{rec[1]}'] * 1e3:.6f} mm; the joint's part of a step over the joint "
          f"{out['joint_exchange_us']:.1f} us (one value per call)")


def _wine():
    return shutil.which("wine") or shutil.which("wine64") or next(
        (p for p in ("/usr/lib/wine/wine64",) if Path(p).is_file()), None)


@pytest.mark.slow  # wine starts a Windows environment (~1 s, 10 s the first time)
@pytest.mark.skipif(_wine() is None, reason="wine is not installed (apt-get install wine64)")
def test_the_windows_dlls_run_the_crossing_in_a_windows_c_master_under_wine(native_archive, libcosim_native,
                                                                           linux_crossing, tmp_path):
    """The same C master cross-compiled for Windows with zig, on the archive's win64 DLLs: the histories
    of F_RL and y_mon_1 with the bits of the Linux run (issue 29.5: no elementary function of the C
    libraries in either model), and so libcosim's peaks."""
    zig = [sys.executable, "-m", "ziglang"]
    exe = tmp_path / "pair_host.exe"
    subprocess.run([*zig, "cc", "-target", "x86_64-windows-gnu", "-O2", "-o", str(exe),
                    str(HERE / "c_host" / "pair_host.c")], check=True, capture_output=True, text=True, timeout=600)
    archive, sc, fmus = native_archive
    rec = _setup_file(sc, fmus, tmp_path / "setup.txt")
    uri = lambda p: "file:///Z:" + p.resolve().as_posix()  # noqa: E731  (wine's Z: is /)
    env = {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(tmp_path / "wine")}
    run = subprocess.run([_wine(), str(exe), *_host_args(fmus, "win64", ".dll", uri), str(tmp_path / "setup.txt"),
                          repr(sc.stop_time), "0.0002"], capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    out = _values(run.stdout)
    F, y = libcosim_native.values["vehicle.F_RL"], libcosim_native.values["mbej.y_mon_1"]
    assert out["steps"] == len(libcosim_native.t)
    assert abs(out[f"max_0_{rec[0]}"] / F.max() - 1) <= 1e-9
    assert abs(out[f"min_1_{rec[1]}"] / y.min() - 1) <= 1e-9
    assert len(_bits(out)) == 2 and _bits(out) == _bits(linux_crossing[0]), (out, linux_crossing[0])


@pytest.mark.slow  # four tools, two archives
def test_every_tool_gives_the_all_native_archive_the_peaks_of_the_pythonfmu_joints(native_archive, fmus_built,
                                                                                  libcosim_native, tmp_path):
    """run-ssp's tools on the all-native archive and on today's (the PythonFMU joint inside): the same
    peaks to 1e-9 (libcosim against libcosim; ecos, fmpy and ecos's executable against libcosim on the
    native archive, the executable's deflections to the 6 decimals of its CSV)."""
    from master import ssp
    from master.cli import main
    archive, sc, fmus = native_archive
    old = tmp_path / "pythonfmu.ssp"
    toml = tmp_path / "run.toml"
    toml.write_text("[run]\nd_in = 0.6\nd_out = 0.8\n")
    assert main(["export-ssp", "--out", str(old), "--scenario", str(toml), "--gap", "80", "--speed", "90",
                 "--fmu-dir", str(fmus["vehicle"][1].parent), "--joint-fmu", str(fmus_built["mbej"]),
                 "--vehicle-fmu", str(next(archive.parent.glob("vehicle-native.fmu")))]) == 0
    ref = libcosim_native.peak_values()
    rel = lambda a, b: float(np.max(np.abs(a / b - 1)))  # noqa: E731
    old_peaks = ssp.run_libcosim(old).peak_values()
    assert rel(old_peaks["F_tire_max"], ref["F_tire_max"]) <= 1e-9
    assert rel(old_peaks["deflection_max"], ref["deflection_max"]) <= 1e-9
    for tool in (ssp.run_ecos, ssp.run_fmpy, ssp.run_ecos_cli):
        res = tool(archive)
        peaks = res.peak_values()
        assert rel(peaks["F_tire_max"], ref["F_tire_max"]) <= 1e-9, tool
        # ecos's executable writes 6 decimals (SspResult.resolution): 5e-7 m on a deflection of 2e-3 m
        shown = np.array([(res.resolution or {}).get(f"mbej.y_mon_{i}", 0.0) for i in range(1, 6)])
        assert np.all(np.abs(peaks["deflection_max"] - ref["deflection_max"])
                      <= 1e-9 * ref["deflection_max"] + shown), tool


@pytest.mark.slow  # qemu emulates an arm64 CPU (about 20 times slower)
@pytest.mark.skipif(shutil.which("qemu-aarch64") is None or not Path("/usr/aarch64-linux-gnu").is_dir(),
                    reason="qemu-user and libc6-arm64-cross are not installed")
def test_the_aarch64_binaries_run_the_crossing_under_qemu(native_archive, native_fmus, native_joint, libcosim_native,
                                                          linux_crossing, tmp_path):
    """The aarch64-linux binaries (in the FMI 3.0 FMUs; one library exports the fmi2 functions too) in the
    C master cross-compiled for aarch64 with zig, under qemu-user: the histories of F_RL and y_mon_1 with
    the bits of the x86_64 Linux run (no fused multiply-add: -ffp-contract=off), and so libcosim's peaks."""
    archive, sc, fmus = native_archive
    exe = tmp_path / "pair_host_arm64"
    subprocess.run([sys.executable, "-m", "ziglang", "cc", "-target", "aarch64-linux-gnu.2.17", "-O2", "-o", str(exe),
                    str(HERE / "c_host" / "pair_host.c")], check=True, capture_output=True, text=True, timeout=600)
    arm = {}
    for role, src in (("vehicle", native_fmus["fmi3"]), ("mbej", design_fmu(sc.joint, native_joint["fmi3"]))):
        md = read_model_description(str(src))
        arm[role] = (md, Path(extract(str(src), str(tmp_path / role))))
    rec = _setup_file(sc, arm, tmp_path / "setup.txt")
    args = []
    for role in ("vehicle", "mbej"):
        md, folder = arm[role]
        args += [str(folder / "binaries" / "aarch64-linux" / f"{md.coSimulation.modelIdentifier}.so"),
                 md.instantiationToken, (folder / "resources").as_uri()]
    run = subprocess.run(["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu", str(exe), *args, str(tmp_path / "setup.txt"),
                          repr(sc.stop_time), "0.0002"], capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stderr[-3000:]
    out = _values(run.stdout)
    F, y = libcosim_native.values["vehicle.F_RL"], libcosim_native.values["mbej.y_mon_1"]
    assert out["steps"] == len(libcosim_native.t)
    assert abs(out[f"max_0_{rec[0]}"] / F.max() - 1) <= 1e-9
    assert abs(out[f"min_1_{rec[1]}"] / y.min() - 1) <= 1e-9
    assert len(_bits(out)) == 2 and _bits(out) == _bits(linux_crossing[0]), (out, linux_crossing[0])
    print(f"\naarch64 under qemu: peak F_RL {out[f'max_0_{rec[0]}']!r} N, libcosim (x86_64) {F.max()!r} N")


@pytest.mark.slow  # three platforms: this one, arm64 under qemu, Windows under wine
def test_the_joint_gives_the_same_bits_on_linux_arm64_and_windows(native_archive, native_joint, tmp_path):
    """The joint alone, driven by the C master with exact forces (no library function), every 7th step
    of another length (its transitions are made with exp, expm1, sin, cos: ours, cosim_common/c/pmath.h):
    every recorded output (the monitor, under a wheel, a weld moment and stress, a bearing force) has
    the same bits on x86_64 Linux, aarch64 Linux (qemu) and x86_64 Windows (wine)."""
    if shutil.which("qemu-aarch64") is None or _wine() is None:
        pytest.skip("needs qemu-user (with libc6-arm64-cross) and wine64")
    archive, sc, _ = native_archive
    src = design_fmu(sc.joint, native_joint["fmi3"])
    md = read_model_description(str(src))
    folder = Path(extract(str(src), str(tmp_path / "joint")))
    vr = {v.name: v for v in md.modelVariables}
    from master.ssp.common import component_parameters
    lines = [f"{'i' if vr[n].type == 'Int32' else 'p'} 1 {vr[n].valueReference} {float(v)!r}"
             for n, v in component_parameters(sc, dt=sc.internal_step_within(2e-4))["mbej"].items()]
    lines += [f"f 1 {vr[f'F_{W}_{i}'].valueReference}" for W in WHEELS for i in range(1, 6)]
    recorded = [f"y_mon_{i}" for i in range(1, 6)] + ["y_beam_RL_3", "v_beam_FR_2", "M_6_1", "sigma_6_5", "F_H_6_1",
                                                      "F_box_3_2"]
    lines += [f"r 1 {vr[n].valueReference}" for n in recorded]
    (tmp_path / "setup.txt").write_text("\n".join(lines) + "\n")
    tail = [str(tmp_path / "setup.txt"), "0.05", "0.0002"]
    joint = lambda plat, ext, uri: ["-", "-", "-", str(folder / "binaries" / plat / f"{md.coSimulation.modelIdentifier}{ext}"),  # noqa: E731
                                    md.instantiationToken, uri(folder / "resources")]
    zig = [sys.executable, "-m", "ziglang", "cc", "-O2"]
    exe = {"linux": tmp_path / "host", "arm": tmp_path / "host_arm", "win": tmp_path / "host.exe"}
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    subprocess.run([cc, "-std=c99", "-O2", "-o", str(exe["linux"]), str(HERE / "c_host" / "pair_host.c"), "-ldl"],
                   check=True, capture_output=True, timeout=600)
    for key, target in (("arm", "aarch64-linux-gnu.2.17"), ("win", "x86_64-windows-gnu")):
        subprocess.run([*zig, "-target", target, "-o", str(exe[key]), str(HERE / "c_host" / "pair_host.c")], check=True,
                       capture_output=True, timeout=600)
    env = {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(tmp_path / "wine")}
    runs = {"linux": [str(exe["linux"]), *joint("x86_64-linux", ".so", lambda p: p.as_uri()), *tail],
            "arm": ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu", str(exe["arm"]),
                    *joint("aarch64-linux", ".so", lambda p: p.as_uri()), *tail],
            "win": [_wine(), str(exe["win"]), *joint("x86_64-windows", ".dll",
                                                     lambda p: "file:///Z:" + p.resolve().as_posix()), *tail]}
    bits = {}
    for key, cmd in runs.items():
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
        assert run.returncode == 0, (key, run.stderr[-2000:])
        out = _values(run.stdout)
        bits[key] = {k: v for k, v in out.items() if k.startswith("bits_")}
        assert len(bits[key]) == len(recorded) and out["steps"] == 250, key
        assert out[f"max_1_{vr['M_6_1'].valueReference}"] != 0.0     # a loaded joint, not zeros
    assert bits["arm"] == bits["linux"] and bits["win"] == bits["linux"], bits
