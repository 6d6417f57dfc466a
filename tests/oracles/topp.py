"""The TOPP-RA passes of redundpost/path/topp.py in Python, operation for operation as
redundpost/native/topp.c computes them: the reference tests/unit/path/test_topp.py compares the
compiled passes with, bit for bit."""

from __future__ import annotations

import math

import numpy as np


def backward(D, X, L0, L1, H0, H1, x_end):
    """The backward pass (redundpost/path/topp.py's docstring): the controllable sets (klo, khi),
    or the grid point whose set is empty."""
    n = len(D)
    klo, khi = [0.0] * (n + 1), [0.0] * (n + 1)
    klo[n] = khi[n] = x_end
    L0, L1, H0, H1, X, D = (z.tolist() for z in (L0, L1, H0, H1, X, D))
    for i in range(n - 1, -1, -1):
        lo_next, hi_next, d2 = klo[i + 1], khi[i + 1], 2.0 * D[i]
        xl, xh = 0.0, X[i]
        # x + d2 L(x) <= hi_next: each lower bound line k, x (1 + d2 lo1_k) <= hi_next - d2 lo0_k
        for k0, k1 in zip(L0[i], L1[i]):
            if k0 == -math.inf:
                continue
            A, B = 1.0 + d2 * k1, hi_next - d2 * k0
            if A > 0.0:
                xh = min(xh, B / A)
            elif A < 0.0:
                xl = max(xl, B / A)
            elif B < 0.0:
                xh = -1.0
        # x + d2 H(x) >= lo_next: each upper bound line l, x (1 + d2 hi1_l) >= lo_next - d2 hi0_l
        for l0, l1 in zip(H0[i], H1[i]):
            if l0 == math.inf:
                continue
            A, B = 1.0 + d2 * l1, lo_next - d2 * l0
            if A > 0.0:
                xl = max(xl, B / A)
            elif A < 0.0:
                xh = min(xh, B / A)
            elif B > 0.0:
                xh = -1.0
        if xh < xl:
            return i, None, None
        klo[i], khi[i] = xl, xh
    return -1, np.array(klo), np.array(khi)


def forward(D, L0, L1, H0, H1, klo, khi, x0):
    """The greedy forward pass from x0."""
    n = len(D)
    x = [x0] + [0.0] * n
    xi = x0
    L0, L1, H0, H1, D, klo, khi = (z.tolist() for z in (L0, L1, H0, H1, D, klo, khi))
    for i in range(n):
        d2 = 2.0 * D[i]
        H = min((h0 + h1 * xi for h0, h1 in zip(H0[i], H1[i])), default=math.inf)
        L = max((l0 + l1 * xi for l0, l1 in zip(L0[i], L1[i])), default=-math.inf)
        u = min(H, (khi[i + 1] - xi) / d2)
        u = max(u, L, (klo[i + 1] - xi) / d2)  # rounding only: K_i guarantees L <= H and a u in reach
        xn = xi + d2 * u
        xn = min(max(xn, klo[i + 1], 0.0), khi[i + 1])
        x[i + 1] = xn
        xi = xn
    return np.array(x)
