"""The CB/XB welds (docs/model.md §8): rows of the bending moment and of the bearing elongation on
the full displacement, the in-element (fixed-end) part of loads next to a bearing, the nominal
stress.  Plain numpy; the functions read the mesh and numbering of an `assembly.MBEJModel`
(``x_nodes_cb``, ``_cb_node_of_xb``, ``_cb_slice``, ``_dof_H_cb``, ``_dof_H_xb``), which offers
them as methods (``weld_moment_rows`` ...).  Equations: ``mbej_fmu/README.md``, "Fatigue stresses".

Rows are XB-major: row ``j * N_CB + i`` belongs to the weld of CB i over XB j.
"""
from __future__ import annotations

import numpy as np

from . import hermite
from .params import N_CB, MBEJParams


def weld_stress(p: MBEJParams, M, F_H):
    """Nominal stress [Pa, tension +] at the CB/XB welds (CB bottom fibre), docs/model.md §8.

    ``sigma = M / W - F_H / A_weld`` with W = ``p.section_modulus()`` (W_Z, or 2 I_Z / HZ) and
    the bearing-force term only if ``p.A_weld > 0`` (F_H is not read otherwise; it may be None).
    M [N m, sagging +] and F_H [N, > 0 in compression] are arrays of one shape, e.g.
    (n_xb, N_CB) or histories (n, n_xb, N_CB).
    """
    sigma = np.asarray(M, float) / p.section_modulus()
    if p.A_weld > 0:
        sigma = sigma - np.asarray(F_H, float) / p.A_weld
    return sigma


def moment_rows(model):
    """Rows of the bending moment of every CB over every XB.

    Returns
    -------
    R : ndarray, shape (n_xb * N_CB, ndof)
        ``(R @ u).reshape(n_xb, N_CB)[j, i]`` is the moment [N m, sagging +: tension at the CB
        bottom, the side of the weld] of CB i at its bearing node x_j, ``E I_Z`` times the mean
        of the end curvatures of the two elements that meet there (the one element at a beam
        end).  Add :func:`moment_load_matrix` for loads that act inside those elements.
    """
    p = model.p
    EI = p.E * p.I_Z
    R = np.zeros((p.n_xb * N_CB, model.ndof))
    for j, node in enumerate(model._cb_node_of_xb):
        sides = hermite.node_curvature_rows(model.x_nodes_cb, node)
        row = EI * sum(r for r, _, _ in sides) / len(sides)
        for i in range(N_CB):
            R[j * N_CB + i, model._cb_slice(i)] = row
    return R


def moment_load_matrix(model, x):
    """The in-element part of the weld moments of point loads at lateral positions x.

    A load inside an element adjacent to a bearing node bends that element between its
    nodes, which the nodal displacements do not show: its clamped-clamped fixed-end moment
    (:func:`hermite.fixed_end_moments`) is added to that element's end moment, halved like
    the mean in :func:`moment_rows`.  Together they give the exact static moment for any load
    position (Hermite elements are nodally exact).

    Parameters
    ----------
    model : assembly.MBEJModel
    x : array_like, shape (p,)
        Lateral load positions [m].

    Returns
    -------
    Q : ndarray, shape (n_xb * N_CB, p * N_CB)
        Moment [N m] per DOWNWARD force [N]; columns w-major like ``F.reshape(-1)`` of
        forces F (p, N_CB) [w, i] (the ModalStepper's force vector); rows as in
        :func:`moment_rows`.  Zero unless a load lies inside an adjacent element.
    """
    x = np.atleast_1d(np.asarray(x, float))
    xn = model.x_nodes_cb
    Q = np.zeros((model.p.n_xb * N_CB, len(x) * N_CB))
    for j, node in enumerate(model._cb_node_of_xb):
        sides = hermite.node_curvature_rows(xn, node)
        for w, xw in enumerate(x):
            c = 0.0
            for _, e, end in sides:
                h, a = xn[e + 1] - xn[e], xw - xn[e]
                if 0 < a < h:
                    c += hermite.fixed_end_moments(h, a)[end]
            if c:
                for i in range(N_CB):
                    Q[j * N_CB + i, w * N_CB + i] = c / len(sides)
    return Q


def bearing_compression_rows(model):
    """Rows D (n_xb * N_CB, ndof) of the sliding-bearing elongation: ``(D @ u)[j * N_CB + i]
    = y_Zi(x_j) - y_Hj(z_i)``, so ``F_H = -k1 D u - c1 D udot`` (XB-major, as F_H.ravel())."""
    D = np.zeros((model.p.n_xb * N_CB, model.ndof))
    r = np.arange(model.p.n_xb * N_CB)
    D[r, model._dof_H_cb.ravel()] = 1.0
    D[r, model._dof_H_xb.ravel()] = -1.0
    return D
