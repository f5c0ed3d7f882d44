"""The CDF 9/7 wavelet transform by lifting, for any image size.

The transform is JPEG 2000's irreversible 9/7 with whole-sample symmetric extension,
so it handles odd lengths without padding (padding 240 rows to 256 would spend bits
on rows nobody sees) and without the border artefacts of periodic extension. A
signal of length n splits into ceil(n/2) low-pass and floor(n/2) high-pass samples;
``levels`` dyadic steps on rows and columns leave the subbands in the usual Mallat
layout (LL top left). The scaling makes the basis nearly orthonormal, so a bit of
any subband is worth about the same squared error, which the bitplane coder relies on.

Compiled with numba: the loops are plain lifting steps, and pure numpy would need
fancy indexing for the symmetric borders at every step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

ALPHA = -1.586134342059924
BETA = -0.052980118572961
GAMMA = 0.882911075530934
DELTA = 0.443506852043971
#: JPEG 2000's scaling constant. Low-pass samples are scaled by sqrt(2)/K and high-pass
#: ones by K/sqrt(2): DC gain sqrt(2) and synthesis basis norms within 2 % of 1.
K = 1.230174104914001


@njit(cache=True, nogil=True)
def _mirror(p: int, n: int) -> int:
    """Whole-sample symmetric extension: x[-p] = x[p], x[n-1+p] = x[n-1-p]."""
    if n == 1:
        return 0
    period = 2 * (n - 1)
    p = p % period
    if p < 0:
        p += period
    return p if p < n else period - p


@njit(cache=True, nogil=True)
def _lift_forward(x: np.ndarray, n: int, out: np.ndarray) -> None:
    """One level on ``x[:n]``: low-pass into ``out[:ceil(n/2)]``, high-pass after it."""
    if n == 1:
        out[0] = x[0]
        return
    y = x[:n].copy()
    for i in range(1, n, 2):
        y[i] += ALPHA * (y[_mirror(i - 1, n)] + y[_mirror(i + 1, n)])
    for i in range(0, n, 2):
        y[i] += BETA * (y[_mirror(i - 1, n)] + y[_mirror(i + 1, n)])
    for i in range(1, n, 2):
        y[i] += GAMMA * (y[_mirror(i - 1, n)] + y[_mirror(i + 1, n)])
    for i in range(0, n, 2):
        y[i] += DELTA * (y[_mirror(i - 1, n)] + y[_mirror(i + 1, n)])
    half = (n + 1) // 2
    for i in range(0, n, 2):
        out[i // 2] = y[i] / K * np.sqrt(2.0)
    for i in range(1, n, 2):
        out[half + i // 2] = y[i] * K / np.sqrt(2.0)


@njit(cache=True, nogil=True)
def _lift_inverse(x: np.ndarray, n: int, out: np.ndarray) -> None:
    """Undo :func:`_lift_forward`: ``x[:n]`` in low|high layout, samples into ``out[:n]``."""
    if n == 1:
        out[0] = x[0]
        return
    half = (n + 1) // 2
    y = np.empty(n)
    for i in range(0, n, 2):
        y[i] = x[i // 2] * K / np.sqrt(2.0)
    for i in range(1, n, 2):
        y[i] = x[half + i // 2] / K * np.sqrt(2.0)
    for i in range(0, n, 2):
        y[i] -= DELTA * (y[_mirror(i - 1, n)] + y[_mirror(i + 1, n)])
    for i in range(1, n, 2):
        y[i] -= GAMMA * (y[_mirror(i - 1, n)] + y[_mirror(i + 1, n)])
    for i in range(0, n, 2):
        y[i] -= BETA * (y[_mirror(i - 1, n)] + y[_mirror(i + 1, n)])
    for i in range(1, n, 2):
        y[i] -= ALPHA * (y[_mirror(i - 1, n)] + y[_mirror(i + 1, n)])
    out[:n] = y


@njit(cache=True, nogil=True)
def forward(image: np.ndarray, levels: int) -> np.ndarray:
    """The 2-D transform of a float image, Mallat layout, same shape."""
    a = image.astype(np.float64).copy()
    h, w = a.shape
    line = np.empty(max(h, w))
    for _ in range(levels):
        if h < 2 and w < 2:
            break
        for r in range(h):
            _lift_forward(a[r, :w].copy(), w, line)
            a[r, :w] = line[:w]
        for c in range(w):
            _lift_forward(a[:h, c].copy(), h, line)
            a[:h, c] = line[:h]
        h, w = (h + 1) // 2, (w + 1) // 2
    return a


@njit(cache=True, nogil=True)
def inverse(coeffs: np.ndarray, levels: int) -> np.ndarray:
    """Undo :func:`forward`."""
    a = coeffs.copy()
    shapes = np.empty((levels, 2), np.int64)
    h, w = a.shape
    used = 0
    for _ in range(levels):
        if h < 2 and w < 2:
            break
        shapes[used, 0], shapes[used, 1] = h, w
        used += 1
        h, w = (h + 1) // 2, (w + 1) // 2
    line = np.empty(max(a.shape[0], a.shape[1]))
    for k in range(used - 1, -1, -1):
        h, w = shapes[k, 0], shapes[k, 1]
        for c in range(w):
            _lift_inverse(a[:h, c].copy(), h, line)
            a[:h, c] = line[:h]
        for r in range(h):
            _lift_inverse(a[r, :w].copy(), w, line)
            a[r, :w] = line[:w]
    return a


def subband_shapes(height: int, width: int, levels: int) -> list[tuple[int, int, int, int]]:
    """The regions (y, x, h, w) of every subband, coarsest first: LL, then per level HL, LH, HH.

    HL is high-pass along x (vertical edges), LH high-pass along y.
    """
    regions: list[tuple[int, int, int, int]] = []
    h, w = height, width
    details: list[list[tuple[int, int, int, int]]] = []
    for _ in range(levels):
        if h < 2 and w < 2:
            break
        lh, lw = (h + 1) // 2, (w + 1) // 2
        details.append([(0, lw, lh, w - lw), (lh, 0, h - lh, lw), (lh, lw, h - lh, w - lw)])
        h, w = lh, lw
    regions.append((0, 0, h, w))
    for level in reversed(details):
        regions.extend(level)
    return regions
