"""Dense algebra on the small blocks of the per-step kernels (3..10 rows), compiled (:mod:`dynamics.jit`).

Plain loops summed left to right: at these sizes a BLAS or LAPACK call costs more than the
arithmetic. :func:`lu_solve` is Gaussian elimination with partial pivoting, the algorithm of
LAPACK's ``gesv``; like ``numpy.linalg.solve`` it refuses an exactly singular matrix.
"""

from __future__ import annotations

import numpy as np

from .jit import kernel


@kernel
def matvec(A, v):
    """``A @ v``."""
    n, m = A.shape
    out = np.zeros(n)
    for i in range(n):
        s = 0.0
        for j in range(m):
            s += A[i, j] * v[j]
        out[i] = s
    return out


@kernel
def matmul(A, B):
    """``A @ B`` (either may be a transposed view: ``matmul(A, B.T)``)."""
    n, k = A.shape
    m = B.shape[1]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for r in range(k):
                s += A[i, r] * B[r, j]
            out[i, j] = s
    return out


@kernel
def lu_solve(A, B):
    """X with A X = B (A n x n, B n x m) by Gaussian elimination with partial pivoting.

    Raises
    ------
    ValueError
        A is exactly singular (a zero pivot), as ``numpy.linalg.solve`` refuses it.
    """
    n, m = A.shape[0], B.shape[1]
    a, b = A.copy(), B.copy()
    for k in range(n):
        p, big = k, abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                p, big = i, abs(a[i, k])
        if big == 0.0:
            raise ValueError("singular matrix")
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
            for j in range(m):
                b[k, j], b[p, j] = b[p, j], b[k, j]
        for i in range(k + 1, n):
            f = a[i, k] / a[k, k]
            for j in range(k + 1, n):
                a[i, j] -= f * a[k, j]
            for j in range(m):
                b[i, j] -= f * b[k, j]
    for i in range(n - 1, -1, -1):
        for j in range(m):
            s = b[i, j]
            for c in range(i + 1, n):
                s -= a[i, c] * b[c, j]
            b[i, j] = s / a[i, i]
    return b


@kernel
def lu_solve_vector(A, v):
    """x with A x = v (:func:`lu_solve` of one right-hand side)."""
    return lu_solve(A, v.copy().reshape((v.shape[0], 1)))[:, 0]
