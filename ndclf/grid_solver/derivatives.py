"""Upwind one-sided spatial derivatives on a grid: first order, ENO2, WENO3 and WENO5.

Every function here takes a value tensor ``V`` of the grid shape and an axis, and returns the pair
``(p_minus, p_plus)`` of left- and right-biased approximations of ∂V/∂x_axis at every node (same
shape as ``V``, units of V per state unit).

Boundaries: a periodic axis wraps (N nodes on [lo, hi), node N ≡ node 0); a non-periodic axis is
extended by ghost cells, ``boundary="linear"`` (default): linear extrapolation,
V_{-k} = V_0 - k (V_1 - V_0), likewise at the top; ``boundary="nondecreasing"``: the same but
never below the end node's value, V_{-k} = V_0 + k max(V_0 - V_1, 0) (the CLVF march: leaving the
box is never cheaper than its edge, see ``clvf.py``).
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor

# Floor of the WENO epsilon: its square must stay a normal float32 number (flat regions would
# otherwise give 0/0).
_TINY = 1e-15

#: ghost cells each scheme needs on each side.
GHOST_WIDTH = {"first": 1, "eno2": 2, "weno3": 2, "weno5": 3}
#: ghost-cell rules of a non-periodic axis (module docstring)
BOUNDARIES = ("linear", "nondecreasing")


def pad_axis(V: Tensor, axis: int, width: int, periodic: bool, boundary: str = "linear") -> Tensor:
    """``V`` extended by ``width`` ghost cells on both ends of ``axis`` (see module docstring)."""
    n = V.shape[axis]
    if periodic:
        return torch.cat([V.narrow(axis, n - width, width), V, V.narrow(axis, 0, width)], dim=axis)
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary must be one of {', '.join(map(repr, BOUNDARIES))}; got "
                         f"{boundary!r}")
    first, second = V.narrow(axis, 0, 1), V.narrow(axis, 1, 1)
    last, before = V.narrow(axis, n - 1, 1), V.narrow(axis, n - 2, 1)
    shape = [1] * V.ndim
    shape[axis] = width
    k = torch.arange(1, width + 1, dtype=V.dtype, device=V.device).reshape(shape)
    slope_low, slope_high = second - first, last - before
    if boundary == "nondecreasing":
        slope_low, slope_high = slope_low.clamp(max=0.0), slope_high.clamp(min=0.0)
    low = first - k.flip(axis) * slope_low
    high = last + k * slope_high
    return torch.cat([low, V, high], dim=axis)


def _differences(V: Tensor, axis: int, h: float, width: int, periodic: bool,
                 boundary: str = "linear") -> Tensor:
    """First divided differences D_k = (V_{k+1} - V_k)/h of the padded array, length N + 2w - 1."""
    P = pad_axis(V, axis, width, periodic, boundary)
    m = P.shape[axis]
    return (P.narrow(axis, 1, m - 1) - P.narrow(axis, 0, m - 1)) / h


def first_order(V: Tensor, axis: int, h: float, periodic: bool,
                boundary: str = "linear") -> tuple[Tensor, Tensor]:
    """First-order one-sided differences: p⁻ = (V_i - V_{i-1})/h, p⁺ = (V_{i+1} - V_i)/h."""
    D = _differences(V, axis, h, 1, periodic, boundary)
    n = V.shape[axis]
    return D.narrow(axis, 0, n), D.narrow(axis, 1, n)


def eno2(V: Tensor, axis: int, h: float, periodic: bool,
         boundary: str = "linear") -> tuple[Tensor, Tensor]:
    """Second-order ENO: one-sided difference plus the smaller-magnitude second-difference
    correction."""
    n = V.shape[axis]
    D = _differences(V, axis, h, 2, periodic, boundary)
    # With 2 ghost cells, D.narrow(axis, j, n)[i] = (V_{i+j-1} - V_{i+j-2}) / h.
    # backward diffs at i-1, i, i+1, i+2
    Dm2, Dm1, D0, Dp1 = (D.narrow(axis, j, n) for j in range(4))
    # second differences (times h): at i-1, i, i+1
    S_im1, S_i, S_ip1 = Dm1 - Dm2, D0 - Dm1, Dp1 - D0

    def smaller(a: Tensor, b: Tensor) -> Tensor:
        return torch.where(a.abs() <= b.abs(), a, b)

    p_minus = Dm1 + 0.5 * smaller(S_im1, S_i)
    p_plus = D0 - 0.5 * smaller(S_i, S_ip1)
    return p_minus, p_plus


def _weno3_side(v1: Tensor, v2: Tensor, v3: Tensor) -> Tensor:
    eps = 1e-6 * torch.maximum(torch.maximum(v1 * v1, v2 * v2), v3 * v3) + _TINY
    a1 = (1.0 / 3.0) / (eps + (v2 - v1) ** 2) ** 2
    a2 = (2.0 / 3.0) / (eps + (v3 - v2) ** 2) ** 2
    return (a1 * 0.5 * (3.0 * v2 - v1) + a2 * 0.5 * (v2 + v3)) / (a1 + a2)


def weno3(V: Tensor, axis: int, h: float, periodic: bool,
          boundary: str = "linear") -> tuple[Tensor, Tensor]:
    """Third-order WENO (two two-point candidates, weights 1/3 and 2/3)."""
    n = V.shape[axis]
    D = _differences(V, axis, h, 2, periodic, boundary)
    # D.narrow(axis, j, n)[i] = (V_{i+j-1} - V_{i+j-2}) / h
    # (V_{i-1}-V_{i-2}), (V_i-V_{i-1}), (V_{i+1}-V_i), (V_{i+2}-V_{i+1})
    d = [D.narrow(axis, j, n) for j in range(4)]
    p_minus = _weno3_side(d[0], d[1], d[2])
    p_plus = _weno3_side(d[3], d[2], d[1])
    return p_minus, p_plus


def weno5(V: Tensor, axis: int, h: float, periodic: bool,
          boundary: str = "linear") -> tuple[Tensor, Tensor]:
    """Fifth-order WENO for Hamilton-Jacobi equations (Jiang & Peng form).

    Both sides share work: with d_k = D_{i+k} (k = 0..5) the six differences around node i, the
    left side uses windows of (d0..d4) and the right side the mirrored (d5..d1), so each
    three-difference window's smoothness terms and candidate stencils are computed once per window
    and read at the offsets each side needs. The WENO epsilon uses the largest d_k² of the six.
    """
    n = V.shape[axis]
    D = _differences(V, axis, h, 3, periodic, boundary)
    # D.narrow(axis, j, m)[i] = (V_{i+j-2} - V_{i+j-3}) / h
    m = n + 3
    # window j: D_j, D_j+1, D_j+2
    a, b, c = D.narrow(axis, 0, m), D.narrow(axis, 1, m), D.narrow(axis, 2, m)
    curv = 13.0 / 12.0 * (a - 2.0 * b + c) ** 2
    left = curv + 0.25 * (a - 4.0 * b + 3.0 * c) ** 2    # β of the upwind-most stencil, left side
    mid = curv + 0.25 * (a - c) ** 2                       # β of the central stencil
    right = curv + 0.25 * (3.0 * a - 4.0 * b + c) ** 2   # β of the downwind-most stencil
    q = (-a + 5.0 * b + 2.0 * c) / 6.0                     # -D_j/6 + 5D_j+1/6 + D_j+2/3
    t = (2.0 * a + 5.0 * b - c) / 6.0                      # D_j/3 + 5D_j+1/6 - D_j+2/6
    p_left = (2.0 * a - 7.0 * b + 11.0 * c) / 6.0
    p_right = (11.0 * a - 7.0 * b + 2.0 * c) / 6.0

    def at(x: Tensor, j: int) -> Tensor:
        return x.narrow(axis, j, n)

    sq = D * D
    vmax = torch.maximum(torch.maximum(torch.maximum(at(sq, 0), at(sq, 1)),
                                       torch.maximum(at(sq, 2), at(sq, 3))),
                         torch.maximum(at(sq, 4), at(sq, 5)))
    eps = 1e-6 * vmax + _TINY  # scale-aware epsilon (Fedkiw, Merriman & Osher)

    def blend(s1, s2, s3, f1, f2, f3):
        w1 = 0.1 / (s1 + eps) ** 2
        w2 = 0.6 / (s2 + eps) ** 2
        w3 = 0.3 / (s3 + eps) ** 2
        return (w1 * f1 + w2 * f2 + w3 * f3) / (w1 + w2 + w3)

    p_minus = blend(at(left, 0), at(mid, 1), at(right, 2), at(p_left, 0), at(q, 1), at(t, 2))
    p_plus = blend(at(right, 3), at(mid, 2), at(left, 1), at(p_right, 3), at(t, 2), at(q, 1))
    return p_minus, p_plus


SCHEME_FUNCTIONS = {"first": first_order, "eno2": eno2, "weno3": weno3, "weno5": weno5}


def upwind_derivatives(V: Tensor, axis: int, h: float, periodic: bool,
                       scheme: str = "first", boundary: str = "linear") -> tuple[Tensor, Tensor]:
    """``(p⁻, p⁺)`` along ``axis`` with the named scheme (``"first" | "eno2" | "weno3" | "weno5"``)
    and ghost-cell rule ``boundary`` (``"linear" | "nondecreasing"``, module docstring)."""
    try:
        fn = SCHEME_FUNCTIONS[scheme]
    except KeyError:
        raise ValueError(f"scheme must be one of {', '.join(map(repr, SCHEME_FUNCTIONS))}; "
                         f"got {scheme!r}") from None
    return fn(V, axis, h, periodic, boundary)
