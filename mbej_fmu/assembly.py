"""The assembled Hermite-element model of the joint (plain numpy/scipy; docs/model.md §4).

Five free-free centre beams on n_xb crossbeams on box bearings: mesh, numbering, the matrices
M, C, K, the rows that load and read the beams at any lateral position, statics and bearing
forces.  The weld rows (docs/model.md §8) are computed in ``welds.py``; `MBEJModel` offers them as
methods.  Equations and verification: ``mbej_fmu/README.md``.

Array conventions used throughout
---------------------------------
* Centre beams are indexed ``i = 0..4`` (CB 1..5), crossbeams ``j = 0..n_xb-1``.
* Loads and outputs at a set of lateral positions ``x`` (shape ``(p,)``) are 2-D arrays of
  shape ``(p, N_CB)``: element ``[w, i]`` belongs to position ``x[w]`` on CB i
  (for the wheels: ``w = 0..3`` for FL, FR, RL, RR).
* :meth:`MBEJModel.influence` returns its rows **CB-major**: row ``i * p + w`` is CB i at
  ``x[w]``.  :func:`rows_to_wi` / :func:`wi_to_rows` convert between the two layouts.
"""
from __future__ import annotations

import numpy as np

from . import hermite, welds
from .params import N_CB, MBEJParams


def rows_to_wi(v, p):
    """Reshape a CB-major vector (N_CB * p,) (index ``i * p + w``) to an array (p, N_CB) [w, i]."""
    return np.asarray(v).reshape(N_CB, p).T


def wi_to_rows(a):
    """Flatten an array (p, N_CB) [w, i] to a CB-major vector (N_CB * p,) (index ``i * p + w``)."""
    return np.ascontiguousarray(np.asarray(a, float).T).reshape(-1)


class MBEJModel:
    """Assembled Hermite-element model of the joint.

    Five free-free centre beams (along x, length L_Z) rest on n_xb crossbeams (along z, length
    W + 2 c_box, on box bearings k2/c2 at their ends z_01 = -c_box and z_02 = W + c_box)
    through sliding bearings k1/c1 that join (x_j on CB i) to (z_i on XB j).  Displacements
    are measured from static equilibrium, y up positive.

    Attributes
    ----------
    p : MBEJParams
        The (validated) parameters.
    ndof : int
        Number of degrees of freedom: (w, theta) at every node, CBs first, then XBs.
    M, C, K : ndarray, shape (ndof, ndof)
        Consistent mass [kg], damping [N s/m] (bearing dashpots, plus steel modal damping
        zeta_s if > 0) and stiffness [N/m] matrices.
    x_nodes_cb : ndarray
        Node positions along each centre beam [m] (the same mesh for all five).
    z_nodes_xb : ndarray
        Node positions along each crossbeam [m].
    """

    def __init__(self, p: MBEJParams = MBEJParams()):
        self.p = p
        x_j = p.x_xb()
        z_i = p.z_axes()
        z_0 = p.z_box()
        # --- centre-beam mesh: nodes at 0, every x_j, L_Z; n_el_cb elements per spacing s_xb
        bp = np.unique(np.concatenate([[0.0], x_j, [p.L_Z]]))
        n_el = [max(1, int(np.ceil(round((b - a) / p.s_xb * p.n_el_cb, 9))))
                for a, b in zip(bp[:-1], bp[1:])]
        self.x_nodes_cb, at = hermite.mesh(bp, n_el)
        self._cb_node_of_xb = at[np.searchsorted(bp, x_j)]
        # --- crossbeam mesh: nodes at z_01, z_1..z_5, z_02; n_el_xb elements per interval
        bz = np.concatenate([[z_0[0]], z_i, [z_0[1]]])
        self.z_nodes_xb, at = hermite.mesh(bz, [p.n_el_xb] * (len(bz) - 1))
        self._xb_node_of_cb = at[1:-1]
        self._xb_node_of_box = at[[0, -1]]
        # --- global numbering
        self.ndof_cb = 2 * len(self.x_nodes_cb)
        self.ndof_xb = 2 * len(self.z_nodes_xb)
        self.ndof = N_CB * self.ndof_cb + p.n_xb * self.ndof_xb
        Kc, Mc = hermite.assemble(self.x_nodes_cb, p.E * p.I_Z, p.rhoA_Z)
        Kh, Mh = hermite.assemble(self.z_nodes_xb, p.E * p.I_H, p.rhoA_H)
        K = np.zeros((self.ndof, self.ndof))
        M = np.zeros((self.ndof, self.ndof))
        C = np.zeros((self.ndof, self.ndof))
        for i in range(N_CB):
            s = self._cb_slice(i)
            K[s, s] = Kc
            M[s, s] = Mc
        for j in range(p.n_xb):
            s = self._xb_slice(j)
            K[s, s] = Kh
            M[s, s] = Mh
        # sliding bearings: dof a (CB i at x_j) and b (XB j at z_i); box bearings: XB ends
        self._dof_H_cb = np.array([[self.cb_dof(i, self._cb_node_of_xb[j]) for i in range(N_CB)]
                                   for j in range(p.n_xb)])          # (n_xb, N_CB)
        self._dof_H_xb = np.array([[self.xb_dof(j, self._xb_node_of_cb[i]) for i in range(N_CB)]
                                   for j in range(p.n_xb)])          # (n_xb, N_CB)
        self._dof_0 = np.array([[self.xb_dof(j, n) for n in self._xb_node_of_box]
                                for j in range(p.n_xb)])             # (n_xb, 2)
        for a, b in zip(self._dof_H_cb.ravel(), self._dof_H_xb.ravel()):
            for mat, k in ((K, p.k1), (C, p.c1)):
                mat[a, a] += k
                mat[b, b] += k
                mat[a, b] -= k
                mat[b, a] -= k
        for d in self._dof_0.ravel():
            K[d, d] += p.k2
            C[d, d] += p.c2
        if p.zeta_s > 0:
            # steel damping: C_s = M Phi diag(2 zeta_s omega) Phi^T M (Phi mass-normalised)
            import scipy.linalg as sla
            w2, phi = sla.eigh(K, M)
            mphi = M @ phi
            C += (mphi * (2 * p.zeta_s * np.sqrt(w2))) @ mphi.T
        self.M, self.C, self.K = M, C, K
        self._chol = None
        self._weld_rows = None

    # ------------------------------------------------------------------ numbering helpers
    def _cb_slice(self, i):
        return slice(i * self.ndof_cb, (i + 1) * self.ndof_cb)

    def _xb_slice(self, j):
        o = N_CB * self.ndof_cb
        return slice(o + j * self.ndof_xb, o + (j + 1) * self.ndof_xb)

    def cb_dof(self, i, node):
        """Global index of the deflection DOF of CB i (0-based) at mesh node ``node``."""
        return i * self.ndof_cb + 2 * node

    def xb_dof(self, j, node):
        """Global index of the deflection DOF of XB j (0-based) at mesh node ``node``."""
        return N_CB * self.ndof_cb + j * self.ndof_xb + 2 * node

    def mirrors(self):
        """The two mirror images of the mesh as signed permutations of the DOFs, ``{"z": (perm,
        sign), "x": (perm, sign)}``: the image v of a displacement u is ``v[perm] = sign * u``.

        "z" mirrors across the joint (z -> W - z): CB i and CB 6 - i swap, each XB's nodes run the
        other way and its slopes dw/dz change sign.  "x" mirrors along it (x -> L_Z - x): each CB's
        nodes run the other way and its slopes dw/dx change sign, XB j and XB n_xb + 1 - j swap.
        The mesh maps onto itself under "z" always (equal beams, bearings at mirrored places: the
        axes z_i = W - z_{6-i}, the boxes at -c_box and W + c_box); under "x" when the crossbeams lie
        symmetrically on the CBs (``x_xb1 + (n_xb - 1) s_xb = L_Z - x_xb1``, the defaults).  Whether
        M, C and K are invariant is for the caller to check (`basis._symmetry_classes`)."""
        n_cb, n_xb = len(self.x_nodes_cb), len(self.z_nodes_xb)
        cb = np.arange(N_CB * self.ndof_cb).reshape(N_CB, n_cb, 2)   # [CB i, node, (w, theta)]
        xb = N_CB * self.ndof_cb + np.arange(self.p.n_xb * self.ndof_xb).reshape(self.p.n_xb, n_xb, 2)

        def signed(cb_image, xb_image, cb_slopes, xb_slopes):
            perm = np.empty(self.ndof, dtype=np.intp)
            perm[cb.ravel()], perm[xb.ravel()] = cb_image.ravel(), xb_image.ravel()
            sign = np.ones(self.ndof)
            sign[cb[..., 1].ravel()] = cb_slopes
            sign[xb[..., 1].ravel()] = xb_slopes
            return perm, sign
        return {"z": signed(cb[::-1], xb[:, ::-1], 1.0, -1.0), "x": signed(cb[:, ::-1], xb[::-1], -1.0, 1.0)}

    # ------------------------------------------------------------------ loads and outputs
    def influence(self, x):
        """Interpolation matrix of the centre-beam deflections at lateral positions x.

        Parameters
        ----------
        x : array_like, shape (p,)
            Lateral positions in [0, L_Z] [m].

        Returns
        -------
        L : ndarray, shape (N_CB * p, ndof)
            CB-major rows: ``(L @ u)[i * p + w]`` is the deflection [m, up +] of CB i (0-based)
            at ``x[w]`` (Hermite shape functions).  ``L @ udot`` gives velocities.  The
            generalised load of DOWNWARD forces F (shape (p, N_CB) [w, i], [N]) is
            ``-L.T @ wi_to_rows(F)``; ``rows_to_wi(L @ u, p)`` gives shape (p, N_CB).
        """
        x = np.atleast_1d(np.asarray(x, float))
        rows = hermite.shape_rows(self.x_nodes_cb, x)
        L = np.zeros((N_CB * len(x), self.ndof))
        for i in range(N_CB):
            L[i * len(x):(i + 1) * len(x), self._cb_slice(i)] = rows
        return L

    def load_vector(self, F, x):
        """Generalised load (ndof,) [N, N m] of downward forces F (p, N_CB) [w, i] at positions x (p,)."""
        F = np.asarray(F, float).reshape(len(np.atleast_1d(x)), N_CB)
        return -self.influence(x).T @ wi_to_rows(F)

    def static_solve(self, F, x):
        """Static displacement (ndof,) [m, rad] under downward forces F (p, N_CB) [N] at x (p,) [m]."""
        import scipy.linalg as sla
        if self._chol is None:
            self._chol = sla.cho_factor(self.K)
        b = self.load_vector(F, x)
        if not np.isfinite(b).all():
            raise ValueError("array must not contain infs or NaNs")   # (as cho_solve's own check says it)
        # the factor is ours and finite: its check, 1.1 million values at every solve, is left out
        return sla.cho_solve(self._chol, b, check_finite=False)

    def static_solve_columns(self, x):
        """``K^-1 L^T`` (ndof, N_CB p): the static displacement under a unit upward force on each CB at
        each position x (p,) [m], columns in `load_vector`'s row order (CB-major): one solve with all
        of them at once (a fifth of the time of as many single solves).  scipy's Cholesky, whose
        import (0.16 s) a warm ``run`` pays here: numpy's LU solve, which needs none, took 45-85 ms
        against 20 (one thread), and a fit solves once per design (fit 5: 210 designs, 80 -> 103 s)."""
        import scipy.linalg as sla
        if self._chol is None:
            self._chol = sla.cho_factor(self.K)
        return sla.cho_solve(self._chol, self.influence(x).T, check_finite=False)

    def natural_frequencies(self, n):
        """The n lowest undamped natural frequencies (n,) [Hz] (``scipy.linalg.eigh(K, M)``)."""
        import scipy.linalg as sla
        w2 = sla.eigh(self.K, self.M, eigvals_only=True, subset_by_index=[0, n - 1])
        return np.sqrt(w2) / (2 * np.pi)

    def bearing_forces(self, u, udot):
        """Forces in the bearings for displacement u and velocity udot (ndof,).

        Returns
        -------
        F_H : ndarray, shape (n_xb, N_CB)
            ``F_H[j, i] = -k1 (y_Zi(x_j) - y_Hj(z_i)) - c1 (ydot_Zi(x_j) - ydot_Hj(z_i))``:
            force of sliding bearing (XB j, CB i) on the centre beam [N, up +]; positive when
            the bearing is compressed (equal and opposite on the crossbeam).
        F_0 : ndarray, shape (n_xb, 2)
            ``F_0[j, h] = -k2 y_Hj(z_0h) - c2 ydot_Hj(z_0h)``: force of box bearing h (0 at
            z_01 = -c_box, 1 at z_02 = W + c_box) on XB j [N, up +]; positive in compression.
        In a static solve under downward loads, ``F_H.sum() == F_0.sum() == total load``.
        """
        p = self.p
        u = np.asarray(u)
        udot = np.zeros_like(u) if udot is None else np.asarray(udot)
        a, b = self._dof_H_cb, self._dof_H_xb
        F_H = -p.k1 * (u[a] - u[b]) - p.c1 * (udot[a] - udot[b])
        F_0 = -p.k2 * u[self._dof_0] - p.c2 * udot[self._dof_0]
        return F_H, F_0

    # ------------------------------------------------------------------ weld quantities (welds.py)
    def weld_moment_rows(self):
        """Rows (n_xb * N_CB, ndof) of the moment of every CB over every XB [N m per m, rad]
        (XB-major; :func:`welds.moment_rows`, computed once)."""
        if self._weld_rows is None:
            self._weld_rows = welds.moment_rows(self)
        return self._weld_rows

    def weld_moment_load_matrix(self, x):
        """In-element part (n_xb * N_CB, p * N_CB) [N m per N] of the weld moments of DOWNWARD
        point loads at lateral positions x (p,) [m] (:func:`welds.moment_load_matrix`)."""
        return welds.moment_load_matrix(self, x)

    def bearing_compression_rows(self):
        """Rows (n_xb * N_CB, ndof) of the sliding-bearing elongation (:func:`welds.bearing_compression_rows`)."""
        return welds.bearing_compression_rows(self)

    def weld_moments(self, u, F=None, x=None):
        """Moments (n_xb, N_CB) [N m, sagging +] of each CB over each XB for a displacement u
        (ndof,), with the in-element part of DOWNWARD forces F (p, N_CB) [N] at x (p,) [m] if
        given: exact for a static solution (docs/model.md §8)."""
        M = self.weld_moment_rows() @ np.asarray(u)
        if F is not None:
            M = M + self.weld_moment_load_matrix(x) @ np.asarray(F, float).reshape(-1)
        return M.reshape(self.p.n_xb, N_CB)
