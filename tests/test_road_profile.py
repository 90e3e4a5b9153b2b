"""The road roughness generator (cosim_common/road.py) and its C twin (cosim_common/c/road.c), issue 28.

- the PSD of the generated profiles, averaged over 20 seeds, within 10 % of ISO 8608's in octave
  bands inside the band (and the same check refuses the neighbouring class);
- SplitMix64 against its published outputs and an independent (numpy uint64) implementation;
  the same seed the same bits, another seed another profile;
- the C twin against Python: tests/test_road_profile_c.py;
- zero at the joint edges, over the joint and outside the stretches; the run-in starts at 0;
- flat and Gd_n0 = 0 give zeros; the refusals name the key or the file; the CSV round trip.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import signal

from cosim_common.parameters import ParameterError
from cosim_common.road import CLASSES, N0, RoadSpec, generate, harmonics, make_grid, splitmix64
from cosim_common.road_file import ProfileFileError, read_profile_csv, write_profile_csv

W = 0.76                       # joint width, 6 B + 5 BZ of the default joint [m]


def _take(stream, n):
    return [next(stream) for _ in range(n)]


# --------------------------------------------------------------------------------------------------
# the spectrum
# --------------------------------------------------------------------------------------------------
def _band_power(gd_n0, w, lo, hi):
    """int_lo^hi Gd_n0 (n/n0)^-w dn [m^2], in closed form."""
    if w == 1:
        return gd_n0 * N0 * math.log(hi / lo)
    return gd_n0 * N0 ** w * (hi ** (1 - w) - lo ** (1 - w)) / (1 - w)


OCTAVES = [(0.0625 * 2 ** i, 0.125 * 2 ** i) for i in range(5)]   # 0.0625 .. 2 cycles/m


def _band_estimates(spec_kw, seeds=range(20)):
    """Per octave band: the Welch estimate of the band's power [m^2], averaged over the seeds.  The
    profiles: 2000 m before the joint, no run-in, the coarsest grid allowed (1/(4 n_max))."""
    est = np.zeros(len(OCTAVES))
    for seed in seeds:
        p = generate(RoadSpec(seed=seed, length_before=2000.0, length_after=0.0, taper=0.0, dx=0.25 / 2.83,
                              **spec_kw), W)
        x = p.left[:p.grid.n_before + 1]
        f, psd = signal.welch(x, fs=1.0 / p.dx, window="hann", nperseg=2 ** 13, detrend="constant")
        df = f[1] - f[0]
        est += [psd[(f >= lo) & (f < hi)].sum() * df for lo, hi in OCTAVES]
    return est / len(seeds)


def _iso(gd_n0, w):
    return np.array([_band_power(gd_n0, w, lo, hi) for lo, hi in OCTAVES])


def test_psd_within_10_percent_of_the_class():
    """Class B, 20 seeds of 2000 m (Welch, Hann, 690 m segments: 0.0014 cycles/m bins, 43 or more
    per octave): each octave band's mean power within 10 % of the integral of ISO's Gd(n).  The
    bands stay an octave inside ISO's band (0.011..2.83), below where the 690 m segments do not
    resolve the longest waves and above where the band's last harmonics leak past its top.  Why
    10 %: each band holds ~25 harmonics, and a band edge that cuts one in half is 2 %; the edge bins
    of the estimate 2 % of an octave's; the seeds' scatter of the band power (harmonics closer than
    a bin beat, the mean over 20 seeds) a few %.  The measured errors are printed (-s).  The
    waviness's effect on the harmonics is checked in closed form below (a second spectrum here would
    double this test's 10-20 s)."""
    est = _band_estimates({"profile": "B"})
    ratios = est / _iso(CLASSES["B"], 2.0)
    print(f"\nclass B: estimate / ISO per octave {[round(float(r), 3) for r in ratios]}, "
          f"worst {np.max(np.abs(ratios - 1)):.1%}")
    assert np.all(np.abs(ratios - 1) <= 0.10), ratios
    # the criterion can fail: these profiles are not class A's (4 times less power), nor of w = 2.5
    assert np.all(est / _iso(CLASSES["A"], 2.0) > 3)
    assert np.max(np.abs(est / _iso(CLASSES["B"], 2.5) - 1)) > 0.10


def test_harmonics_carry_the_band_variance():
    """sum a_k^2 / 2 = int Gd dn over [n_min, n_max] to 1e-4 (midpoint rule in ln n, du^2/24 ~ 3e-5;
    w = 1, 2, 2.5), each a_k^2 / 2 = Gd(n_k) dn_k to round-off, the frequencies log-spaced (constant
    ratio) inside the band, the bands tiling it."""
    for w in (2.0, 2.5, 1.0):
        spec = RoadSpec(profile="custom", Gd_n0=256e-6, waviness=w)
        n, dn, a, phi = harmonics(spec)
        want = _band_power(spec.Gd_n0, w, spec.n_min, spec.n_max)
        assert abs(np.sum(a ** 2) / 2 / want - 1) < 1e-4, w
        assert np.allclose(a ** 2 / 2, spec.Gd_n0 * (n / N0) ** -w * dn, rtol=1e-13, atol=0)
    spec = RoadSpec(profile="C")
    n, dn, a, phi = harmonics(spec)
    assert np.allclose(n[1:] / n[:-1], n[1] / n[0], rtol=1e-12) and spec.n_min < n[0] < n[-1] < spec.n_max
    assert abs(dn.sum() / (spec.n_max - spec.n_min) - 1) < 1e-12
    assert np.all((phi >= 0) & (phi < 2 * math.pi))


# --------------------------------------------------------------------------------------------------
# SplitMix64 and reproducibility
# --------------------------------------------------------------------------------------------------
def _splitmix64_numpy(seed, n):
    """An independent implementation: numpy's wrapping uint64 arithmetic."""
    s, out = np.uint64(seed), []
    with np.errstate(over="ignore"):
        for _ in range(n):
            s = s + np.uint64(0x9E3779B97F4A7C15)
            z = (s ^ (s >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            out.append(int(z ^ (z >> np.uint64(31))))
    return out


def test_splitmix64_reference_values():
    """The published outputs (Rosetta Code's SplitMix64 task, seed 1234567; Vigna's splitmix64.c from
    state 0), checked before against the numpy implementation below, and 1000 outputs of several
    seeds equal to that implementation's."""
    assert _take(splitmix64(1234567), 5) == [6457827717110365317, 3203168211198807973, 9817491932198370423,
                                             4593380528125082431, 16408922859458223821]
    assert _take(splitmix64(0), 3) == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
    for seed in (0, 1, 1234567, 2 ** 63 - 1, 0xDEADBEEF):
        assert _take(splitmix64(seed), 1000) == _splitmix64_numpy(seed, 1000), seed


def test_same_seed_same_bits_other_seed_other_profile():
    a, b = generate(RoadSpec(profile="C", seed=7), W), generate(RoadSpec(profile="C", seed=7), W)
    assert a.left.tobytes() == b.left.tobytes() and a.right.tobytes() == b.right.tobytes()
    assert a.left.tobytes() == a.right.tobytes()       # one profile for both tracks
    c = generate(RoadSpec(profile="C", seed=8), W)
    assert np.max(np.abs(a.left - c.left)) > 0.1 * np.max(np.abs(a.left))
    assert a.describe()["generator"] == "splitmix64" and a.describe()["seed"] == 7
    assert json.loads(json.dumps(a.describe()))["Gd_n0"] == 256e-6 and a.describe()["grid_dx"] == a.dx


# --------------------------------------------------------------------------------------------------
# the joint, the ends, the run-in
# --------------------------------------------------------------------------------------------------
def test_zero_at_the_edges_over_the_joint_and_outside():
    spec = RoadSpec(profile="D", seed=11)
    p = generate(spec, W)
    g = p.grid
    ib, iw = g.n_before, g.n_before + g.n_joint
    assert p.z[ib] == 0.0 and p.z[iw] == W                    # both edges are nodes
    assert np.allclose(np.diff(p.z), p.dx, rtol=0, atol=1e-14) and p.dx <= spec.dx
    assert p.left[ib] == 0.0 and p.left[iw] == 0.0
    assert p.elevation(0.0) == 0.0 and p.elevation(W) == 0.0
    assert np.all(p.left[ib:iw + 1] == 0)
    inside = np.random.default_rng(0).uniform(0.0, W, 1000)
    assert np.all(p.elevation(inside) == 0) and np.all(p.elevation(inside, "right") == 0)
    # rough on both sides, right up to the edges
    assert np.max(np.abs(p.left[:ib])) > 1e-3 and np.max(np.abs(p.left[iw + 1:])) > 1e-3
    assert p.left[ib - 1] != 0 and p.left[iw + 1] != 0
    # flat beyond the stretches, and the run-out ends at 0
    assert p.z[0] <= -spec.length_before and p.z[-1] >= W + spec.length_after
    assert p.left[0] == 0.0 and p.left[-1] == 0.0
    outside = np.r_[np.linspace(-100, p.z[0], 50), np.linspace(p.z[-1], 100, 50)]
    assert np.all(p.elevation(outside) == 0)
    beyond = (p.z <= -spec.length_before) | (p.z >= W + spec.length_after)   # nodes at or past the far ends
    assert np.all(p.left[beyond] == 0) and np.count_nonzero(p.left[~beyond]) >= p.z.size - g.n_joint - 4
    # piecewise linear between the nodes
    i = ib - 40
    assert p.elevation(0.5 * (p.z[i] + p.z[i + 1])) == pytest.approx(0.5 * (p.left[i] + p.left[i + 1]), abs=1e-18)


def test_the_run_in_starts_at_zero_and_ends_at_the_taper():
    """With the run-in: 0 at the far end, the raised cosine's (pi s / 2 taper)^2 slope-free start,
    and from ``taper`` metres on exactly the profile without it."""
    kw = {"profile": "C", "seed": 4}
    with_, without = generate(RoadSpec(**kw), W), generate(RoadSpec(taper=0.0, **kw), W)
    s = with_.z + 20.0                             # distance from the stretch's far end
    before = np.arange(with_.z.size) <= with_.grid.n_before
    assert with_.left[0] == 0.0 and without.left[0] == 0.0
    ramp = before & (s > 0) & (s < 3.0)
    window = 0.5 - 0.5 * np.cos(np.pi * s[ramp] / 3.0)
    assert np.allclose(with_.left[ramp], without.left[ramp] * window, rtol=1e-12, atol=0)
    assert abs(with_.left[1]) < 1e-3 * np.max(np.abs(without.left[:50]))
    full = before & (s >= 3.0)
    assert with_.left[full].tobytes() == without.left[full].tobytes()
    assert np.max(np.abs(without.left[ramp] - with_.left[ramp])) > 1e-4     # the run-in does something
    after = np.arange(with_.z.size) >= with_.grid.n_before + with_.grid.n_joint
    assert np.all(with_.left[after & (with_.z < W + 10 - 3)] == without.left[after & (with_.z < W + 10 - 3)])
    assert with_.left[-1] == 0.0 and abs(with_.left[-2]) < 1e-3 * np.max(np.abs(without.left[after]))


def test_flat_and_zero_amplitude_give_zeros():
    for spec in (RoadSpec(), RoadSpec(profile="flat", seed=5), RoadSpec(profile="custom", Gd_n0=0.0, seed=5)):
        p = generate(spec, W)
        assert p.left.size > 100 and np.all(p.left == 0) and np.all(p.right == 0), spec
        assert not np.any(np.signbit(p.left))
    assert np.any(generate(RoadSpec(profile="A", seed=5), W).left != 0)


def test_the_grid():
    g = make_grid(0.76, 0.05, 20.0, 10.0)
    assert (g.n_joint, g.dx) == (16, 0.76 / 16) and g.n_before * g.dx >= 20.0 > (g.n_before - 1) * g.dx
    assert make_grid(0.0, 0.05, 1.0, 1.0).dx == 0.05
    assert RoadSpec().dx == 0.05 and RoadSpec(n_max=10.0).dx == 0.025
    with pytest.raises(ParameterError, match=r"road\.dx"):
        make_grid(0.76, 1e-7, 20.0, 10.0)


# --------------------------------------------------------------------------------------------------
# refusals
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, key", [
    ({"profile": "F"}, "road.profile"), ({"profile": "b"}, "road.profile"),
    ({"profile": "custom"}, "road.Gd_n0"), ({"profile": "custom", "Gd_n0": -1e-6}, "road.Gd_n0"),
    ({"profile": "custom", "Gd_n0": math.nan}, "road.Gd_n0"), ({"profile": "B", "Gd_n0": 1e-6}, "road.Gd_n0"),
    ({"profile": "flat", "Gd_n0": 1e-6}, "road.Gd_n0"),
    ({"waviness": -2.0}, "road.waviness"), ({"waviness": 6.0}, "road.waviness"),
    ({"seed": -1}, "road.seed"), ({"seed": 2 ** 63}, "road.seed"), ({"seed": 1.5}, "road.seed"),
    ({"seed": True}, "road.seed"), ({"n_min": 3.0}, "road.n_min"), ({"n_min": 0.0}, "road.n_min"),
    ({"n_max": -1.0}, "road.n_max"), ({"length_before": -1.0}, "road.length_before"),
    ({"length_after": -0.5}, "road.length_after"), ({"n_harmonics": 0}, "road.n_harmonics"),
    ({"n_harmonics": 10 ** 6}, "road.n_harmonics"), ({"taper": math.inf}, "road.taper"),
    ({"dx": 0.0}, "road.dx"), ({"dx": -0.05}, "road.dx"), ({"dx": 0.2}, "road.dx")])
def test_spec_refusals_name_the_key(kw, key):
    with pytest.raises(ParameterError) as e:
        RoadSpec(**kw)
    assert e.value.name == key and key in str(e.value)


def test_good_specs_pass():
    for kw in ({"profile": "E", "seed": 2 ** 63 - 1}, {"profile": "B", "Gd_n0": 64e-6},
               {"profile": "custom", "Gd_n0": 0.0, "waviness": 5.0}, {"length_before": 0.0, "length_after": 0.0}):
        RoadSpec(**kw)


# --------------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------------
def _write(path, text):
    path.write_text(text)
    return path


def _measured(path, z, header="z_m,elevation_mm", values=None):
    values = 3.0 * np.sin(z) if values is None else values
    return _write(path, header + "\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(z.tolist(), values.tolist())))


def test_csv_round_trip(tmp_path):
    p = generate(RoadSpec(profile="C", seed=21), W)
    path = write_profile_csv(tmp_path / "road_profile.csv", p)
    assert path.read_text().splitlines()[0] == "z_m,left_m,right_m"
    q = read_profile_csv(path, W, length_before=20.0, length_after=10.0, taper=0.0, dx=0.05)
    assert json.loads(json.dumps(q.describe()))["file"] == str(path)
    assert q.z.tobytes() == p.z.tobytes()
    assert q.left.tobytes() == p.left.tobytes() and q.right.tobytes() == p.right.tobytes()


def test_csv_units_tracks_and_the_cut(tmp_path):
    z = np.arange(-30.0, 15.0, 0.02)
    one = read_profile_csv(_measured(tmp_path / "mm.csv", z, "# measured\nz_m, elevation_mm"), W)
    s = 3e-3 * np.sin(one.z)
    ib, iw = one.grid.n_before, one.grid.n_before + one.grid.n_joint
    far = (one.z > -17.0) & (one.z < 0)                # beyond the run-in: the file, shifted to 0 at z = 0
    assert np.allclose(one.left[far], s[far] - 0.0, atol=1e-6)
    assert one.left[ib] == 0 and one.left[iw] == 0 and np.all(one.left[ib:iw] == 0)
    exit_ = (one.z > W) & (one.z < W + 7.0)
    assert np.allclose(one.left[exit_], s[exit_] - 3e-3 * np.sin(W), atol=1e-6)
    assert one.left.tobytes() == one.right.tobytes() and one.left[0] == 0.0 and one.left[-1] == 0.0
    text = "z_m,left_m,right_m\n" + "".join(f"{v!r},{0.001 * v!r},{-0.002 * v!r}\n" for v in z.tolist())
    two = read_profile_csv(_write(tmp_path / "two.csv", text), W, taper=0.0)
    assert two.left[0] == 0.0             # the first node is at or before -length_before
    assert np.allclose(two.left[1:ib + 1], 0.001 * two.z[1:ib + 1], rtol=0, atol=1e-15)
    assert np.allclose(two.right[1:ib + 1], -0.002 * two.z[1:ib + 1], rtol=0, atol=1e-15)


def _rows(z, values):
    return "".join(f"{a},{b}\n" for a, b in zip(z, values))


@pytest.mark.parametrize("case, problem", [
    ("nan", "non-finite"), ("inf", "non-finite"), ("short", "too short"), ("decreasing", "not strictly increasing"),
    ("repeated", "not strictly increasing"), ("coarse", "too coarse"), ("empty", "empty"),
    ("comments only", "empty"), ("header only", "no rows"), ("missing", "cannot be read"),
    ("no unit", "no unit"), ("bad first column", "first column"), ("text", "not numbers"), ("ragged", "fields")])
def test_csv_refusals_name_the_file(tmp_path, case, problem):
    z = np.round(np.arange(-25.0, 12.0, 0.05), 10).tolist()
    v = [0.0] * len(z)
    path = tmp_path / f"{case.replace(' ', '_')}.csv"
    body = {
        "nan": "z_m,elevation_m\n" + _rows(z[:100], v) + "-20.0,nan\n",
        "inf": "z_m,elevation_m\n" + _rows(z, v[:-1] + [math.inf]),
        "short": "z_m,elevation_m\n" + _rows(z[:-60], v),
        "decreasing": "z_m,elevation_m\n" + _rows(z[:300] + [z[298]] + z[300:], v + [0.0]),
        "repeated": "z_m,elevation_m\n" + _rows(z[:300] + [z[299]] + z[300:], v + [0.0]),
        "coarse": "z_m,elevation_m\n" + _rows(z[:200] + z[203:], v),
        "empty": "",
        "comments only": "# nothing here\n\n",
        "header only": "z_m,elevation_m\n",
        "no unit": "z_m,elevation\n" + _rows(z, v),
        "bad first column": "t_s,elevation_m\n" + _rows(z, v),
        "text": "z_m,elevation_m\n" + _rows(z[:10], v) + "abc,0\n",
        "ragged": "z_m,elevation_m\n" + _rows(z[:10], v) + "1.0,2.0,3.0\n",
    }.get(case)
    if body is not None:
        path.write_text(body)
    with pytest.raises(ProfileFileError) as e:
        read_profile_csv(path, W)
    assert str(path) in str(e.value) and problem in str(e.value), str(e.value)
    # the same file without its defect is read
    if case in ("nan", "short", "decreasing", "coarse"):
        read_profile_csv(_write(tmp_path / "good.csv", "z_m,elevation_m\n" + _rows(z, v)), W)
