"""The pure-Python implementation of the vehicle's contact and time steps: the reference.

`PythonBackend` does for a `vehicle_fmu.model.Vehicle` what `vehicle_fmu.compiled.CompiledBackend`
does in C: the setup (`vehicle_fmu.assembly`: static loads, matrices, tires, segments, written into
the vehicle's array), the contact of the four tires at a time t (`contact`), and the Zhai steps
(`advance`, `advance_span`).  It reads and writes the state in the vehicle's array
(`vehicle_fmu.state.VehicleState`), so both implementations hold the same state.

The tire contact (docs/model.md §3) is `vehicle_fmu.tire`; the surface under a tire is the list
of segments (decks at their offsets, centre-beam tops at dh_i + the beam displacement under the
wheel) and, for bridging or the supported patch, the gaps between them (`surface`).  With a road
profile (`vehicle_fmu.model.Vehicle.set_road`) a deck under a tire is, within the patch, the
sequence of the profile's linear pieces (`surface_of`): sloped pieces are passed to the tire as
*ramps* (lo, hi, wa, g), a deck part on which the profile is level stays one flat segment.
"""
from __future__ import annotations

import math

import numpy as np

from cosim_common import clock
from cosim_common.zhai import zhai_update, zhai_update_ratio

from . import layout
from .layout import ROAD_LEVELS
from .assembly import (check_frozen_patch, make_tires, static_tire_loads, surface_segments, vehicle_matrices,
                       wheel_paths)
from .params import N_CB, WHEELS


class PythonBackend:
    """Contact and steps of a vehicle in pure Python, on its `VehicleState` ``state``."""

    impl = "python"

    def __init__(self, state, vp, sp, rp):
        self.state, self.vp, self.rp = state, vp, rp
        self.F_static = static_tire_loads(vp)
        self.M, self.C, self.K, self.T = vehicle_matrices(vp)
        self.Minv = 1.0 / np.diag(self.M)
        self.tires = make_tires(vp, rp, self.F_static)
        check_frozen_patch(vp, sp, rp)
        self.x_wheels = wheel_paths(vp, rp.x_LR)
        self.wheelbase = vp.l1 + vp.l2  # [m]
        self._segments = surface_segments(sp)
        # the gaps between consecutive segments are needed for bridging and the supported patch
        self._use_gaps = rp.bridging > 0.0 or rp.patch_supported
        # (x0, dx, n, (left, right), slopes, 1 / dx, sloped, upper, grid) (`set_road`) or None: flat decks
        self._road = None
        self._rough = False  # the road has a sloped cell (`_belt_guess`)
        self._write_constants()

    def _write_constants(self):
        """The constants into the array, as ``vehicle_setup`` leaves them (so the state reads alike)."""
        s, a, at = self.state, self.state.array, layout.OFFSET
        a[at["DT"]], a[at["ZSTART"]], a[at["SPEED"]] = self.rp.dt, self.rp.z_start, self.rp.v
        a[at["WHEELBASE"]], a[at["R0"]] = self.wheelbase, self.vp.r0
        a[at["NSEG"]], a[at["USE_GAPS"]] = len(self._segments), float(self._use_gaps)
        for w, t in enumerate(self.tires):
            s.tires[w] = [float(getattr(t, attr)) for _, attr in layout.TIRE_FIELDS]
        s.segs[:len(self._segments)] = self._segments
        s.F_static[:] = self.F_static
        s.x_wheels[:] = self.x_wheels
        s.M_diag[:] = np.diag(self.M)
        s.Minv[:] = self.Minv
        s.C[...] = self.C
        s.K[...] = self.K
        s.T[...] = self.T

    # ------------------------------------------------------------------ contact
    def reset(self):
        """Static equilibrium on flat rigid ground at t = 0, beam inputs zero, evaluated."""
        s = self.state
        s.array[layout.STATE_START:] = 0.0
        s.first = True
        s.fb[:] = [t.f_b_static for t in self.tires]
        s.stale = True
        self.evaluate()

    def evaluate(self):
        s = self.state
        if s.stale:
            self.contact(s.time(self.rp.dt))
            s.stale = False

    def contact(self, t):
        """Contact forces at time t from the current X, V and the (extrapolated) beam inputs."""
        s = self.state
        zf = self.rp.z_start + self.rp.v * t
        zr = zf - self.wheelbase
        tau = t - s.t_set
        F_beam = np.zeros((4, N_CB))
        F_tire = np.empty(4)
        a_patch = np.empty(4)
        X, V, fb = s.X, s.V, s.fb
        beam_y, beam_v = s.beam_y.tolist(), s.beam_v.tolist()
        guess = self._belt_guess()
        for w in range(4):
            zk = zf if w < 2 else zr
            F, fbw, a = self.tire(w, zk, X.item(3 + w), V.item(3 + w), beam_y[w], beam_v[w], tau, guess[w],
                                  F_beam[w])
            if not math.isfinite(F):
                raise FloatingPointError(f"tire {WHEELS[w]}: non-finite contact force at t = {t!r} s")
            fb[w] = fbw
            F_tire[w] = F
            a_patch[w] = a
        s.array[layout.OFFSET["FBNOW"]] = 1.0
        s.F_beam[...] = F_beam
        s.F_tire[:] = F_tire
        s.a_patch[:] = a_patch
        s.axles[:] = (zf, zr)
        R = np.zeros(layout.N_DOF)
        R[3:7] = F_tire - self.F_static
        s.A[:] = self.Minv * (R - self.C @ V - self.K @ X)

    def _belt_guess(self):
        """The start values of the four belt roots: the last roots, or on a rough road (one with a sloped
        cell: there they move by more than the Newton's acceptance step from one step to the next) at
        the first evaluation after a step, once three steps are known, the last three steps' roots
        extrapolated, 3 f1 - 3 f2 + f3 (as vehicle_fmu/c/vehicle.c's belt_guess)."""
        s = self.state
        if not self._rough or s.fb_now or not s.array.item(layout.OFFSET["NFBH"]) >= 3.0:  # (any restored value)
            return s.fb.tolist()
        return [3.0 * f1 - 3.0 * f2 + f3 for f1, f2, f3 in s.fb_hist.tolist()]

    def tire(self, w, zk, y_w, ydot_w, by, bv, tau, f_b_guess, F_beam_row):
        """Contact of tire w at position zk [m]: beam elevations by + bv tau (+ dh) [m], velocities bv
        [m/s]; writes its force on each centre beam into F_beam_row (5,) and returns (F, f_b, a)."""
        segs, tags, gaps, gtags, ramps = self.surface_of(w, zk, by, bv, tau, y_w)
        gout = None if gaps is None else [[0.0, 0.0] for _ in gaps]
        out = [0.0] * len(segs)
        F, fb, a = self.tires[w].contact(y_w, ydot_w, segs, f_b_guess, out, gaps, gout, ramps)
        for k, i in enumerate(tags):
            if i >= 0:
                F_beam_row[i] = out[k]
        if gout:
            # lever rule: the share of a bridged gap on a centre beam is part of its contact force
            for (ia, ib), (Pa, Pb) in zip(gtags, gout):
                if ia >= 0:
                    F_beam_row[ia] += Pa
                if ib >= 0:
                    F_beam_row[ib] += Pb
        return F, fb, a

    def set_road(self, road):
        """The road profile under the decks: (x0, dx, n, (left, right)) (checked by `Vehicle.set_road`)
        or None (flat decks).  Kept with each track's slope per cell, (v[j+1] - v[j]) / dx, and the
        tables of `_road_level` (as vehicle_fmu/c/road_deck.c's vehicle_road_new)."""
        if road is None:
            self._road = None
            self._rough = False
            return
        x0, dx, n, tracks = road
        slopes = tuple([(v[j + 1] - v[j]) / dx for j in range(n - 1)] for v in tracks)
        sloped = []  # per track: the cells before j with a slope != 0 (a deck part's level in one look-up)
        upper = []   # per track: level k, the largest of v[j .. j + 2^(k+1) - 1] (`_road_max`)
        for v, slope in zip(tracks, slopes):
            acc = [0.0]
            for g in slope:
                acc.append(acc[-1] + (1.0 if g != 0.0 else 0.0))
            sloped.append(acc)
            levels, below, h = [], v, 1
            while len(levels) < ROAD_LEVELS and 2 * h <= n:
                below = [below[j + h] if below[j + h] > below[j] else below[j] for j in range(n - 2 * h + 1)]
                levels.append(below)
                h *= 2
            upper.append(levels)
        grid = [x0 + j * dx for j in range(n)]  # the grid points, as the contact computes them
        self._road = (x0, dx, n, tracks, slopes, 1.0 / dx, tuple(sloped), tuple(upper), grid)
        self._rough = sloped[0][-1] > 0.0 or sloped[1][-1] > 0.0  # a level road is the flat decks

    def surface(self, zk, by, bv, tau=0.0):
        """See `vehicle_fmu.model.Vehicle.surface`."""
        return self._surface(zk, by, bv, tau, None)[:4]

    def surface_of(self, w, zk, by, bv, tau=0.0, y_w=None):
        """See `vehicle_fmu.model.Vehicle.surface_of`."""
        road = self._road
        if road is None:
            return self._surface(zk, by, bv, tau, None)
        c = None if y_w is None else self.tires[w].y_Ts - y_w
        t = w & 1
        return self._surface(zk, by, bv, tau, (road[3][t], road[4][t], road[6][t], road[7][t]), c)

    def _surface(self, zk, by, bv, tau, v, c=None):
        """The surface under a tire at zk on the road track v = (values, slopes) (None: flat decks);
        with c = y_Ts - y_w (the tread's largest possible compression, f_b >= 0) only the road pieces
        that reach into the circle of radius r0 - (c + their part's highest point) below the axle,
        where alone the tread can touch them, are kept."""
        r0 = self.vp.r0
        segs = []
        tags = []
        ramps = []
        for lo, hi, i, dh in self._segments:
            lo_k = lo - zk
            hi_k = hi - zk
            if hi_k <= -r0 or lo_k >= r0:
                continue
            lo_k = -r0 if lo_k < -r0 else lo_k
            hi_k = r0 if hi_k > r0 else hi_k
            if i < 0:
                if v is not None:
                    level, w_level, top = self._road_level(v, zk, lo_k, hi_k)
                    if level:  # the profile is level on this deck part: one flat segment
                        dh = dh + w_level
                    else:
                        rho = r0
                        if c is not None:
                            e = c + (dh + top)
                            if e <= 0.0:
                                continue
                            rho = math.sqrt(e * (2.0 * r0 - e)) if e < r0 else r0
                        self._road_pieces(v, zk, lo_k, hi_k, dh, ramps, rho)
                        continue
                segs.append((lo_k, hi_k, dh, 0.0, i))
            else:
                y = by[i] + bv[i] * tau
                if dh:
                    y += dh
                segs.append((lo_k, hi_k, y, bv[i], i))
            tags.append(i)
        gaps = gtags = None
        if self._use_gaps:
            gaps, gtags = self._gaps(zk, by, bv, tau, v)
        return segs, tags, gaps, gtags, ramps

    def _cell(self, zk, xi):
        """The grid cell j (0 <= j <= n - 2) with t_j <= xi < t_j+1, t_j = x0 + j dx - zk (the last
        cell for xi at or past its end): a guess by 1 / dx, then the grid points themselves decide."""
        road = self._road
        n, grid = road[2], road[8]
        u = ((xi + zk) - road[0]) * road[5]
        j = (int(u) if u < n - 2 else n - 2) if u > 0.0 else 0  # floor, clipped to 0 .. n - 2
        if j < n - 2 and grid[j + 1] - zk <= xi:
            j += 1
            while j < n - 2 and grid[j + 1] - zk <= xi:
                j += 1
            return j  # t_j <= xi: no step back
        while j > 0 and grid[j] - zk > xi:
            j -= 1
        return j

    @staticmethod
    def _road_max(vals, upper, a, b):
        """The largest of the grid values vals[a .. b] (a <= b): two look-ups of the range-maximum
        tables (more for over 2^(ROAD_LEVELS + 1) values)."""
        count = b - a + 1
        k = 0
        while k < len(upper) and (2 << k) <= count:
            k += 1
        if k == 0:
            return vals[a]
        up = upper[k - 1]
        h = 1 << k
        m = up[a]
        j = a + h
        while j + h - 1 < b:
            if up[j] > m:
                m = up[j]
            j += h
        if up[b - h + 1] > m:
            m = up[b - h + 1]
        return m

    def _road_level(self, v, zk, lo, hi):
        """Whether the profile is level over the deck part [lo, hi] (every cell it covers of slope 0,
        and 0 if it reaches off the grid), that level, and an upper bound of the profile there (the
        covered cells' grid values, and 0 off the grid)."""
        x0, n, grid = self._road[0], self._road[2], self._road[8]
        vals, _, sloped, upper = v
        t0 = x0 - zk
        tn = grid[n - 1] - zk
        off = lo < t0 or hi > tn
        if not (lo < tn and hi > t0):
            return True, 0.0, 0.0
        ja = self._cell(zk, lo if lo > t0 else t0)
        e = hi if hi < tn else tn
        jb = self._cell(zk, e)
        if not grid[jb] - zk < e:
            jb -= 1
        level = True
        top = 0.0 if off else -math.inf
        if jb >= ja:  # the cells ja .. jb: their slopes, and the grid values ja .. jb + 1
            if sloped[jb + 1] != sloped[ja]:
                level = False
            m = self._road_max(vals, upper, ja, jb + 1)
            if m > top:
                top = m
        if off and vals[ja] != 0.0:
            level = False
        return level, vals[ja], top

    def _road_pieces(self, v, zk, lo, hi, dh, out, rho):
        """Append to ``out`` the linear pieces (lo, hi, wa, g) of the profile v over the deck part
        [lo, hi] (patch coordinates) of a deck at offset dh that reach into |xi| < rho: elevation wa
        at lo, slope g; 0 (the offset alone) outside the grid."""
        x0, n, grid = self._road[0], self._road[2], self._road[8]
        v, slope = v[:2]
        t0 = x0 - zk
        tn = grid[n - 1] - zk
        x = lo
        if x < t0:
            end = hi if hi < t0 else t0
            if end > -rho and x < rho:
                out.append((x, end, dh, 0.0))
            x = end
        if x < hi and x < tn and x < rho:
            j = self._cell(zk, x if x > -rho else -rho)
            tj = grid[j] - zk
            if tj > x:  # the cells before -rho are out of reach
                x = tj
            while x < hi and j < n - 1 and x < rho:
                tj1 = grid[j + 1] - zk  # the next cell's tj
                g = slope[j]
                end = hi if hi < tj1 else tj1
                if end > x:
                    if end > -rho:
                        out.append((x, end, dh + (v[j] + g * (x - tj)), g))
                    x = end
                j += 1
                tj = tj1
        if x < hi and x < rho and hi > -rho:
            out.append((x, hi, dh, 0.0))

    def _road_at(self, v, zk, xi):
        """The profile v at patch coordinate xi [m] (0 outside the grid)."""
        x0, n, grid = self._road[0], self._road[2], self._road[8]
        v, slope = v[:2]
        if not (x0 - zk <= xi <= grid[n - 1] - zk):
            return 0.0
        j = self._cell(zk, xi)
        return v[j] + slope[j] * (xi - (grid[j] - zk))

    def _gaps(self, zk, by, bv, tau, v=None):
        """The gaps reaching into the patch of a tire at zk, in patch coordinates, for the tire's
        virtual surfaces: list of (lo, hi, za, zb, wa, va, wb, vb) (see `vehicle_fmu.tread.tread_force`)
        and the beam indices (or -1 for a deck) of the supports before and after each gap."""
        r0 = self.vp.r0
        gaps = []
        tags = []
        seg = self._segments
        for n in range(len(seg) - 1):
            za = seg[n][1] - zk
            zb = seg[n + 1][0] - zk
            if zb <= -r0 or za >= r0:
                continue
            ends = []
            for (lo, hi, i, dh), edge in ((seg[n], za), (seg[n + 1], zb)):
                if i < 0:
                    if v is not None:  # the deck's edge on the road
                        dh = dh + self._road_at(v, zk, edge)
                    ends += [dh, 0.0]
                else:
                    y = by[i] + bv[i] * tau
                    if dh:
                        y += dh
                    ends += [y, bv[i]]
            gaps.append((max(za, -r0), min(zb, r0), za, zb, *ends))
            tags.append((seg[n][2], seg[n + 1][2]))
        return gaps, tags

    # ------------------------------------------------------------------ steps
    def advance(self, n):
        """n internal Zhai steps of dt (`cosim_common.zhai.zhai_update`)."""
        s = self.state
        dt = self.rp.dt
        for _ in range(int(n)):
            self.evaluate()
            A = s.A
            X, V = zhai_update(s.X, s.V, A, s.A_prev, dt, s.first)
            s.X[:] = X
            s.V[:] = V
            s.first = False
            s.A_prev[:] = A
            s.n_steps += 1
            s.stale = True
            s.step_taken()

    def advance_span(self, n, last):
        """n steps of dt, then one of ``last`` (see `vehicle_fmu.model.Vehicle.advance_span`)."""
        if n and self.state.h_prev is not None:
            self._step_of(self.rp.dt)
            n -= 1
        if n:
            self.advance(n)
        if last > 0.0:
            self._step_of(last)

    def _step_of(self, h):
        """One Zhai step of length h (0 < h <= dt) with the ratio to the previous step."""
        s = self.state
        dt = self.rp.dt
        self.evaluate()
        A = s.A
        h_prev = s.h_prev
        r = h / (dt if h_prev is None else h_prev)
        X, V = zhai_update_ratio(s.X, s.V, A, s.A_prev, h, r, s.first)
        s.X[:] = X
        s.V[:] = V
        s.first = False
        s.A_prev[:] = A
        if h == dt:
            s.n_steps += 1
            s.h_prev = None
        else:
            s.t_part = clock.add(s.t_part, h)
            s.h_prev = h
        s.stale = True
        s.step_taken()
