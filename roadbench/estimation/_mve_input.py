"""The MVE filter's input checks (:mod:`roadbench.estimation.mve`): shapes, finiteness,
rank H = p; each raises ``ValueError`` with the offending name."""

from __future__ import annotations

import numpy as np


def _as_matrix(name: str, value: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _check_system(
    A: np.ndarray, G: np.ndarray, C: np.ndarray, H: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square, got shape {A.shape}")
    n = A.shape[0]
    G = np.asarray(G, dtype=float)
    if G.ndim != 2 or G.shape[0] != n:
        raise ValueError(f"G must have shape ({n}, p), got {G.shape}")
    p = G.shape[1]
    C = np.asarray(C, dtype=float)
    if C.ndim != 2 or C.shape[1] != n:
        raise ValueError(f"C must have shape (m, {n}), got {C.shape}")
    m = C.shape[0]
    A = _as_matrix("A", A, (n, n))
    G = _as_matrix("G", G, (n, p))
    C = _as_matrix("C", C, (m, n))
    H = _as_matrix("H", H, (m, p))
    rank = int(np.linalg.matrix_rank(H)) if p else 0
    if rank != p:
        raise ValueError(f"MVE needs rank H = p = {p}; got rank {rank}")
    return A, G, C, H


def _check_noise(Q: np.ndarray, R: np.ndarray, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    Q = _as_matrix("Q", Q, (n, n))
    R = _as_matrix("R", R, (m, m))
    return 0.5 * (Q + Q.T), 0.5 * (R + R.T)


def _check_data(
    y: np.ndarray, x0: np.ndarray, m: int, n: int
) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != m:
        raise ValueError(f"y must have shape (N, {m}), got {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("y contains NaN or infinite values")
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (n,):
        raise ValueError(f"x0 must have {n} entries, got {x0.size}")
    return y, x0
