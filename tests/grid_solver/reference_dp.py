"""An independent reference for the grid CLVF: semi-Lagrangian dynamic programming in numpy.

V_{k+1}(x) = max(g(x), e^{γΔ} min_u V_k(x + Δ f(x, u))), iterated from V_0 = g until it stops
changing, with multilinear interpolation (periodic axes wrapped, other axes clamped to the box).
First order in Δ and h (error O(Δ + h²/Δ)); written without any ndclf code.
"""

from __future__ import annotations

import itertools

import numpy as np


def _interp(V, axes, periodic, pts):
    """Multilinear interpolation of V (shape of the axes) at points (M, d)."""
    d = len(axes)
    lo_idx, frac = [], []
    for i in range(d):
        a = axes[i]
        h = a[1] - a[0]
        n = len(a)
        s = (pts[:, i] - a[0]) / h
        if periodic[i]:
            s = np.mod(s, n)
            i0 = np.minimum(np.floor(s).astype(int), n - 1)
            lo_idx.append((i0, (i0 + 1) % n))
        else:
            s = np.clip(s, 0, n - 1)
            i0 = np.minimum(np.floor(s).astype(int), n - 2)
            lo_idx.append((i0, i0 + 1))
        frac.append(s - i0)
    out = np.zeros(pts.shape[0])
    for corner in itertools.product((0, 1), repeat=d):
        w = np.ones(pts.shape[0])
        idx = []
        for i, c in enumerate(corner):
            idx.append(lo_idx[i][c])
            w = w * (frac[i] if c else 1 - frac[i])
        out += w * V[tuple(idx)]
    return out


def semi_lagrangian_clvf(axes, periodic, velocity, controls, g, gamma, step, tol=1e-7,
                         max_iter=20000):
    """Reference CLVF on the grid ``axes`` (list of 1-D arrays).

    Args:
        velocity: ``velocity(X, u) -> (M, d)`` for node states X (M, d) and one control u.
        controls: list of control vectors to minimize over.
        g: target values on the grid (shape of the axes).
        gamma: decay rate (1/s); step: Δ in s.
    """
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
    feet = [mesh + step * velocity(mesh, u) for u in controls]
    V = g.copy()
    growth = np.exp(gamma * step)
    for _ in range(max_iter):
        best = np.min([_interp(V, axes, periodic, p) for p in feet], axis=0).reshape(V.shape)
        new = np.maximum(g, growth * best)
        if np.max(np.abs(new - V)) < tol:
            return new
        V = new
    return V
