"""DEBT's embedded bitplane coder: set partitioning plus context-adaptive arithmetic coding.

The coder sees the quantised wavelet magnitudes of every subband of every component
as one flat array (see :func:`run` for the layout) and codes them bitplane by
bitplane, from the top plane down, in three passes per plane (the fractional
bitplanes of EBCOT, which put the bits that buy most quality first):

1. *propagation*: insignificant coefficients next to a significant one (the likeliest
   to become significant) get a significance bit, and a sign bit if they turn;
2. *refinement*: coefficients significant since an earlier plane get their next bit;
3. *cleanup*: what is left, through a quadtree per subband (SPECK/EZBC style set
   partitioning): one bit says whether a block holds a newly significant coefficient,
   so large empty areas cost a bit or two per plane.

Every bit goes through an adaptive binary range coder with contexts from the
neighbourhood (EBCOT's significance, sign and refinement contexts) and, for quadtree
nodes, their level, their significant neighbours and the co-located node of the
parent subband (one level coarser). Contexts start from trained priors
(:mod:`umci.codecs.priors`).

The stream is embedded: the encoder stops when the output reaches its byte budget,
and the decoder stops before the first decision that would need a byte it does not
have. Every decision the decoder takes from real bytes is the encoder's, so any
prefix decodes to exactly the coefficients its bits describe, and decoding more
bytes only adds bits. Encoder and decoder share this one module (``decoding``
chooses), so their control flow cannot drift apart.

Compiled with numba: about a hundred thousand context-coded decisions per image are
far too many for the Python interpreter within the 50 ms an image may take.

Longer than the project's 500-line guide on purpose: the range coder, the contexts
and the three passes are one compiled unit whose order of decisions the encoder and
the decoder must follow alike; split, that order would be spread over modules.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Columns of the per-subband table ``bands``.
B_OFF, B_H, B_W, B_ORIENT, B_CCLASS, B_PARENT, B_SAMERES, B_LEVELS = range(8)
BAND_COLUMNS = 8
#: Quadtree levels above the coefficients, at most (a 4096-wide subband needs 12).
MAX_TREE = 13
#: The lowest plane a magnitude can have bits in and still fit the int64 ``known``.
MAX_PLANE = 62
#: What :func:`run` returns when its arrays do not describe a consistent layout.
LAYOUT_ERROR = -2
ORIENT_LL, ORIENT_HL, ORIENT_LH, ORIENT_HH = range(4)

# Range coder state, in one int64 array so numba functions can share it.
S_LOW, S_RANGE, S_CACHE, S_CACHE_SIZE, S_POS, S_CODE, S_EXHAUSTED, S_SKIP, S_LIMIT = range(9)
STATE_SIZE = 9
TOP = np.int64(1) << 32
RANGE_MIN = np.int64(1) << 24
PROB_BITS = 16
PROB_ONE = np.int64(1) << PROB_BITS
PROB_MARGIN = 32
#: Counts are halved above this total (in half-units), so the model keeps adapting.
COUNT_LIMIT = 600

# Context layout.
# Few contexts on purpose: a 500-byte image codes about 4000 bits, and every extra
# context is one more probability to learn from them (measured: splitting the
# significance contexts by parent, orientation or resolution lost up to 0.1 dB).
N_SIG = 2 * 9
N_SIGN = 2 * 5
N_REF = 2 * 3
#: Quadtree node contexts tell apart levels 1, 2, 3 and 4 or more.
NODE_LEVELS = 4
N_NODE = 2 * NODE_LEVELS * 3 * 2
CTX_SIG = 0
CTX_SIGN = CTX_SIG + N_SIG
CTX_REF = CTX_SIGN + N_SIGN
CTX_NODE = CTX_REF + N_REF
N_CONTEXTS = CTX_NODE + N_NODE

#: Propagation codes coefficients whose significance context is at least this one
#: first: they are the likeliest to turn significant, so their bits buy the most.
STRONG_CONTEXT = 5

#: Reconstruction inside the last known interval: newly significant magnitudes lie
#: low in their interval (wavelet coefficients are roughly Laplacian), refined ones
#: nearer the middle.
BIAS_SIGNIFICANT = 0.375
BIAS_REFINED = 0.5


def new_state(limit: int) -> np.ndarray:
    """A fresh range coder state; ``limit`` is the byte budget of the coded part."""
    st = np.zeros(STATE_SIZE, np.int64)
    st[S_RANGE] = 0xFFFFFFFF
    st[S_CACHE_SIZE] = 1
    st[S_SKIP] = 1  # the first byte out of the coder is always 0: not sent
    st[S_LIMIT] = limit
    return st


def new_contexts(prior: np.ndarray | None = None, weight: int = 0) -> np.ndarray:
    """Per context: counts (in half-units) of zeros and ones, then a tally of both.

    The counts start from ``prior`` (probability of a zero, 16-bit, per context) worth
    ``weight`` observations, or from the KT estimator's 1/2, 1/2. A few hundred
    contexts learning from scratch cost a noticeable share of a 500-byte image, so
    DEBT starts them from probabilities measured on other pictures. The tally counts
    what was coded, undisturbed by the halving, for training such priors.
    """
    ctx = np.zeros((N_CONTEXTS, 4), np.int64)
    ctx[:, :2] = 1
    if prior is not None and weight:
        zeros = (prior.astype(np.int64) * (2 * weight)) >> PROB_BITS
        ctx[:, 0] = np.maximum(zeros, 1)
        ctx[:, 1] = np.maximum(2 * weight - zeros, 1)
    return ctx


@njit(cache=True, nogil=True, inline="always")
def _prob0(ctx: np.ndarray, c: int) -> int:
    p = (ctx[c, 0] << PROB_BITS) // (ctx[c, 0] + ctx[c, 1])
    return min(max(p, PROB_MARGIN), PROB_ONE - PROB_MARGIN)


@njit(cache=True, nogil=True, inline="always")
def _adapt(ctx: np.ndarray, c: int, bit: int) -> None:
    ctx[c, 2 + bit] += 1
    ctx[c, bit] += 2
    if ctx[c, 0] + ctx[c, 1] > COUNT_LIMIT:
        ctx[c, 0] = (ctx[c, 0] + 1) >> 1
        ctx[c, 1] = (ctx[c, 1] + 1) >> 1


@njit(cache=True, nogil=True)
def _shift_low(st: np.ndarray, buf: np.ndarray) -> None:
    low = st[S_LOW]
    if low < 0xFF000000 or low >= TOP:
        carry = low >> 32
        temp = st[S_CACHE]
        while True:
            if st[S_SKIP]:
                st[S_SKIP] = 0
            elif st[S_POS] < buf.shape[0]:
                buf[st[S_POS]] = (temp + carry) & 0xFF
                st[S_POS] += 1
            temp = 0xFF
            st[S_CACHE_SIZE] -= 1
            if st[S_CACHE_SIZE] == 0:
                break
        st[S_CACHE] = (low >> 24) & 0xFF
    st[S_CACHE_SIZE] += 1
    st[S_LOW] = (low & 0x00FFFFFF) << 8


@njit(cache=True, nogil=True)
def _encode(st: np.ndarray, buf: np.ndarray, ctx: np.ndarray, c: int, bit: int) -> int:
    """Code ``bit`` in context ``c``; -1 once the budget is used up (stop coding)."""
    if st[S_POS] >= st[S_LIMIT]:
        return -1
    bound = (st[S_RANGE] >> PROB_BITS) * _prob0(ctx, c)
    if bit == 0:
        st[S_RANGE] = bound
    else:
        st[S_LOW] += bound
        st[S_RANGE] -= bound
    while st[S_RANGE] < RANGE_MIN:
        st[S_RANGE] <<= 8
        _shift_low(st, buf)
    _adapt(ctx, c, bit)
    return bit


@njit(cache=True, nogil=True)
def _fetch(st: np.ndarray, buf: np.ndarray) -> bool:
    """Shift the next byte into the decoder's window; False when there is none."""
    if st[S_POS] >= st[S_LIMIT]:
        st[S_EXHAUSTED] = 1
        return False
    st[S_CODE] = ((st[S_CODE] << 8) | buf[st[S_POS]]) & 0xFFFFFFFF
    st[S_POS] += 1
    return True


@njit(cache=True, nogil=True)
def start_decoder(st: np.ndarray, buf: np.ndarray) -> None:
    """Fill the decoder's 4-byte window."""
    for _ in range(4):
        if not _fetch(st, buf):
            return


@njit(cache=True, nogil=True)
def _decode(st: np.ndarray, buf: np.ndarray, ctx: np.ndarray, c: int) -> int:
    """The next bit in context ``c``; -1 when the window would need a missing byte."""
    if st[S_EXHAUSTED]:
        return -1
    bound = (st[S_RANGE] >> PROB_BITS) * _prob0(ctx, c)
    if st[S_CODE] < bound:
        st[S_RANGE] = bound
        bit = 0
    else:
        st[S_CODE] -= bound
        st[S_RANGE] -= bound
        bit = 1
    while st[S_RANGE] < RANGE_MIN:
        st[S_RANGE] <<= 8
        if not _fetch(st, buf):
            break
    _adapt(ctx, c, bit)
    return bit


@njit(cache=True, nogil=True)
def flush(st: np.ndarray, buf: np.ndarray) -> None:
    """Write out what the encoder still holds (when every plane was coded in budget)."""
    for _ in range(5):
        _shift_low(st, buf)


@njit(cache=True, nogil=True, inline="always")
def _code(
    decoding: bool, st: np.ndarray, buf: np.ndarray, ctx: np.ndarray, c: int, bit: int
) -> int:
    if decoding:
        return _decode(st, buf, ctx, c)
    return _encode(st, buf, ctx, c, bit)


@njit(cache=True, nogil=True, inline="always")
def _sig_context(h: int, v: int, d: int, orient: int) -> int:
    """EBCOT's nine significance contexts from neighbour counts."""
    if orient == ORIENT_HL:
        h, v = v, h
    if orient == ORIENT_HH:
        hv = h + v
        if d >= 3:
            return 8
        if d == 2:
            return 7 if hv >= 1 else 6
        if d == 1:
            return 5 if hv >= 2 else (4 if hv == 1 else 3)
        return 2 if hv >= 2 else hv
    if h == 2:
        return 8
    if h == 1:
        return 7 if v >= 1 else (6 if d >= 1 else 5)
    if v == 2:
        return 4
    if v == 1:
        return 3
    return 2 if d >= 2 else d


@njit(cache=True, nogil=True)
def tree_shapes(bands: np.ndarray, tree: np.ndarray) -> int:
    """Fill ``tree[b, k] = (offset, rows, cols)`` of every quadtree level; return the node count.

    -1 if a subband needs more levels than ``tree`` has room for.
    """
    total = 0
    for b in range(bands.shape[0]):
        h, w = bands[b, B_H], bands[b, B_W]
        k = 0
        while h > 1 or w > 1:
            h, w = (h + 1) // 2, (w + 1) // 2
            k += 1
            if k >= tree.shape[1]:
                return -1  # deeper than the table holds: refuse rather than write past it
            tree[b, k, 0], tree[b, k, 1], tree[b, k, 2] = total, h, w
            total += h * w
        bands[b, B_LEVELS] = k
    return total


@njit(cache=True, nogil=True)
def layout_ok(bands: np.ndarray, tree: np.ndarray, count: int, nodes: int, top_plane: int) -> bool:
    """Whether the subband and quadtree tables keep every index of the kernels in range.

    The kernels run without bounds checks and the payload steers which coefficients
    and nodes they visit, so this proves once, up front, what the loops then rely on:
    every subband non-empty and inside ``count`` coefficients (an empty one would put
    its quadtree root on its neighbour's first coefficient, or past the end of the
    arrays: the heap corruption of issue 17), its quadtree levels halving down to one
    root node and lying inside ``nodes``, at most ``MAX_TREE`` of them (so the cleanup
    stack, at most ``3 * MAX_TREE + 1`` deep, fits), its parent a real subband and
    its orientation and component class naming real contexts.
    """
    nb = bands.shape[0]
    if bands.shape[1] < BAND_COLUMNS or tree.shape[0] < nb or tree.shape[1] < MAX_TREE + 1:
        return False
    if tree.shape[2] < 3 or not -1 <= top_plane <= MAX_PLANE:
        return False
    for b in range(nb):
        off, h, w = bands[b, B_OFF], bands[b, B_H], bands[b, B_W]
        if h < 1 or w < 1 or off < 0 or off + h * w > count:
            return False
        if not (0 <= bands[b, B_ORIENT] <= ORIENT_HH and 0 <= bands[b, B_CCLASS] <= 1):
            return False
        if not -1 <= bands[b, B_PARENT] < nb:
            return False
        levels = bands[b, B_LEVELS]
        if not 0 <= levels <= MAX_TREE:
            return False
        rows, cols = h, w
        for k in range(1, levels + 1):
            rows, cols = (rows + 1) // 2, (cols + 1) // 2
            base = tree[b, k, 0]
            if tree[b, k, 1] != rows or tree[b, k, 2] != cols or base < 0:
                return False
            if base + rows * cols > nodes:
                return False
        if rows != 1 or cols != 1:
            return False
    return True


@njit(cache=True, nogil=True)
def node_maxima(bands: np.ndarray, tree: np.ndarray, mag: np.ndarray, nodemax: np.ndarray) -> bool:
    """The largest magnitude under every quadtree node (the encoder's set tests).

    False (and nothing written) if the tables do not fit the arrays.
    """
    if not layout_ok(bands, tree, mag.shape[0], nodemax.shape[0], -1):
        return False
    for b in range(bands.shape[0]):
        off, h, w = bands[b, B_OFF], bands[b, B_H], bands[b, B_W]
        for k in range(1, bands[b, B_LEVELS] + 1):
            base, kh, kw = tree[b, k, 0], tree[b, k, 1], tree[b, k, 2]
            for i in range(kh):
                for j in range(kw):
                    m = 0
                    for di in range(2):
                        for dj in range(2):
                            ci, cj = 2 * i + di, 2 * j + dj
                            if k == 1:
                                if ci < h and cj < w:
                                    m = max(m, mag[off + ci * w + cj])
                            else:
                                pkh, pkw = tree[b, k - 1, 1], tree[b, k - 1, 2]
                                if ci < pkh and cj < pkw:
                                    m = max(m, nodemax[tree[b, k - 1, 0] + ci * pkw + cj])
                    nodemax[base + i * kw + j] = m
    return True


@njit(cache=True, nogil=True, inline="always")
def _pixel_sig(sig: np.ndarray, bands: np.ndarray, b: int, i: int, j: int) -> int:
    if b < 0 or i >= bands[b, B_H] or j >= bands[b, B_W]:
        return 0
    return sig[bands[b, B_OFF] + i * bands[b, B_W] + j]


@njit(cache=True, nogil=True, inline="always")
def _node_sig(
    sig: np.ndarray, nodesig: np.ndarray, bands: np.ndarray, tree: np.ndarray,
    b: int, k: int, i: int, j: int,
) -> int:  # fmt: skip
    if b < 0 or k > bands[b, B_LEVELS]:
        return 0
    if k == 0:
        return _pixel_sig(sig, bands, b, i, j)
    if i >= tree[b, k, 1] or j >= tree[b, k, 2]:
        return 0
    return nodesig[tree[b, k, 0] + i * tree[b, k, 2] + j]


@njit(cache=True, nogil=True, inline="always")
def _neighbours(sig: np.ndarray, idx: int, i: int, j: int, h: int, w: int) -> tuple[int, int, int]:
    """Significant neighbours of a coefficient: horizontal, vertical, diagonal."""
    hc, vc, dc = 0, 0, 0
    if j > 0:
        hc += sig[idx - 1]
    if j + 1 < w:
        hc += sig[idx + 1]
    if i > 0:
        vc += sig[idx - w]
        if j > 0:
            dc += sig[idx - w - 1]
        if j + 1 < w:
            dc += sig[idx - w + 1]
    if i + 1 < h:
        vc += sig[idx + w]
        if j > 0:
            dc += sig[idx + w - 1]
        if j + 1 < w:
            dc += sig[idx + w + 1]
    return hc, vc, dc


@njit(cache=True, nogil=True)
def _code_coefficient(
    decoding: bool, st: np.ndarray, buf: np.ndarray, ctx: np.ndarray,
    bands: np.ndarray, tree: np.ndarray, b: int, i: int, j: int, n: int,
    mag: np.ndarray, sign: np.ndarray, sig: np.ndarray, sig_plane: np.ndarray,
    low_plane: np.ndarray, known: np.ndarray, nodesig: np.ndarray, band_sig: np.ndarray,
    hc: int, vc: int, dc: int,
) -> int:  # fmt: skip
    """Significance (and sign) of one insignificant coefficient at plane n; -1: stop."""
    off, h, w = bands[b, B_OFF], bands[b, B_H], bands[b, B_W]
    orient, cc = bands[b, B_ORIENT], bands[b, B_CCLASS]
    idx = off + i * w + j
    c = CTX_SIG + cc * 9 + _sig_context(hc, vc, dc, orient)
    bit = _code(decoding, st, buf, ctx, c, 0 if decoding else (mag[idx] >> n) & 1)
    if bit <= 0:
        return bit
    if _code_sign(decoding, st, buf, ctx, sig, sign, idx, i, j, h, w, cc) < 0:
        return -1
    band_sig[b] += 1
    sig[idx] = 1
    sig_plane[idx] = n
    low_plane[idx] = n
    known[idx] = np.int64(1) << n
    for k in range(1, bands[b, B_LEVELS] + 1):
        nodesig[tree[b, k, 0] + (i >> k) * tree[b, k, 2] + (j >> k)] = 1
    return 1


@njit(cache=True, nogil=True)
def run(
    decoding: bool,
    bands: np.ndarray,
    tree: np.ndarray,
    top_plane: int,
    mag: np.ndarray,
    sign: np.ndarray,
    nodemax: np.ndarray,
    buf: np.ndarray,
    st: np.ndarray,
    ctx: np.ndarray,
    sig: np.ndarray,
    sig_plane: np.ndarray,
    low_plane: np.ndarray,
    known: np.ndarray,
    nodesig: np.ndarray,
) -> int:
    """Code (or decode) planes ``top_plane`` .. 0; return the plane it stopped in (-1: all).

    Layout: subband ``b`` holds ``bands[b, B_H] x bands[b, B_W]`` coefficients at
    ``mag[bands[b, B_OFF]:]`` row by row, coarsest subbands first; its parent (the
    subband one level coarser with the same orientation, or the LL band for the
    coarsest details) is ``bands[b, B_PARENT]`` (-1 for none). The decoder fills
    ``sign``, ``known`` (magnitude bits decoded), ``sig_plane`` (plane where each
    coefficient became significant) and ``low_plane`` (lowest plane decoded).

    :data:`LAYOUT_ERROR` (nothing coded) if the arrays do not fit the tables: every
    index the loops take is proven in range here (:func:`layout_ok`), never assumed.
    """
    count = sig.shape[0]
    if (
        min(sig_plane.shape[0], low_plane.shape[0], known.shape[0], sign.shape[0]) < count
        or (not decoding and (mag.shape[0] < count or nodemax.shape[0] < nodesig.shape[0]))
        or ctx.shape[0] < N_CONTEXTS
        or ctx.shape[1] < 4
        or st[S_POS] < 0
        or (decoding and st[S_LIMIT] > buf.shape[0])
        or not layout_ok(bands, tree, count, nodesig.shape[0], top_plane)
    ):
        return LAYOUT_ERROR
    nb = bands.shape[0]
    coded_at = np.full(sig.shape[0], 127, np.int8)
    # Significant coefficients per subband: a subband with none has nothing to
    # propagate or refine, so its scans are skipped (high planes, empty chroma).
    band_sig = np.zeros(nb, np.int64)
    stack = np.empty((4 * MAX_TREE + 8, 3), np.int64)
    for n in range(top_plane, -1, -1):
        # 1. Propagation: first the coefficients with strong neighbourhoods, then the rest.
        for strong in (True, False):
            for b in range(nb):
                if band_sig[b] == 0:
                    continue
                off, h, w, orient = (
                    bands[b, B_OFF],
                    bands[b, B_H],
                    bands[b, B_W],
                    bands[b, B_ORIENT],
                )
                for i in range(h):
                    for j in range(w):
                        idx = off + i * w + j
                        if sig[idx] or coded_at[idx] == n:
                            continue
                        hc, vc, dc = _neighbours(sig, idx, i, j, h, w)
                        if hc + vc + dc == 0:
                            continue
                        if strong and _sig_context(hc, vc, dc, orient) < STRONG_CONTEXT:
                            continue
                        coded_at[idx] = n
                        if _code_coefficient(
                            decoding, st, buf, ctx, bands, tree, b, i, j, n, mag, sign, sig,
                            sig_plane, low_plane, known, nodesig, band_sig, hc, vc, dc,
                        ) < 0:  # fmt: skip
                            return n
        # 2. Refinement.
        for b in range(nb):
            if band_sig[b] == 0:
                continue
            off, h, w, cc = bands[b, B_OFF], bands[b, B_H], bands[b, B_W], bands[b, B_CCLASS]
            for i in range(h):
                for j in range(w):
                    idx = off + i * w + j
                    if not sig[idx] or sig_plane[idx] <= n:
                        continue
                    if sig_plane[idx] == n + 1:
                        hc, vc, dc = _neighbours(sig, idx, i, j, h, w)
                        r = 1 if hc + vc + dc > 0 else 0
                    else:
                        r = 2
                    c = CTX_REF + cc * 3 + r
                    bit = _code(decoding, st, buf, ctx, c, 0 if decoding else (mag[idx] >> n) & 1)
                    if bit < 0:
                        return n
                    known[idx] |= np.int64(bit) << n
                    low_plane[idx] = n
        # 3. Cleanup through each subband's quadtree.
        for b in range(nb):
            off, h, w = bands[b, B_OFF], bands[b, B_H], bands[b, B_W]
            cc, parent, same = bands[b, B_CCLASS], bands[b, B_PARENT], bands[b, B_SAMERES]
            stack[0, 0], stack[0, 1], stack[0, 2] = bands[b, B_LEVELS], 0, 0
            depth = 1
            while depth > 0:
                depth -= 1
                k, i, j = stack[depth, 0], stack[depth, 1], stack[depth, 2]
                if k == 0:
                    idx = off + i * w + j
                    if sig[idx] or coded_at[idx] == n:
                        continue
                    hc, vc, dc = _neighbours(sig, idx, i, j, h, w)
                    if _code_coefficient(
                        decoding, st, buf, ctx, bands, tree, b, i, j, n, mag, sign, sig,
                        sig_plane, low_plane, known, nodesig, band_sig, hc, vc, dc,
                    ) < 0:  # fmt: skip
                        return n
                    continue
                kh, kw = tree[b, k, 1], tree[b, k, 2]
                node = tree[b, k, 0] + i * kw + j
                if not nodesig[node]:
                    near = 0
                    for di in range(-1, 2):
                        for dj in range(-1, 2):
                            ii, jj = i + di, j + dj
                            if (di or dj) and 0 <= ii < kh and 0 <= jj < kw:
                                near += nodesig[tree[b, k, 0] + ii * kw + jj]
                    pk = k if same else k - 1
                    ps = _node_sig(sig, nodesig, bands, tree, parent, pk, i, j)
                    level = min(k, NODE_LEVELS) - 1
                    c = CTX_NODE + ((cc * NODE_LEVELS + level) * 3 + min(near, 2)) * 2 + ps
                    truth = 0 if decoding else (1 if nodemax[node] >> n else 0)
                    bit = _code(decoding, st, buf, ctx, c, truth)
                    if bit < 0:
                        return n
                    if not bit:
                        continue
                    nodesig[node] = 1
                # Children, pushed in reverse so they are visited in raster order.
                ch = h if k == 1 else tree[b, k - 1, 1]
                cw = w if k == 1 else tree[b, k - 1, 2]
                for q in range(3, -1, -1):
                    ci, cj = 2 * i + (q >> 1), 2 * j + (q & 1)
                    if ci < ch and cj < cw:
                        stack[depth, 0], stack[depth, 1], stack[depth, 2] = k - 1, ci, cj
                        depth += 1
    return -1


@njit(cache=True, nogil=True, inline="always")
def _code_sign(
    decoding: bool, st: np.ndarray, buf: np.ndarray, ctx: np.ndarray, sig: np.ndarray,
    sign: np.ndarray, idx: int, i: int, j: int, h: int, w: int, cc: int,
) -> int:  # fmt: skip
    """EBCOT's sign coding: predicted from the signs of significant neighbours."""
    hs, vs = 0, 0
    if j > 0 and sig[idx - 1]:
        hs += sign[idx - 1]
    if j + 1 < w and sig[idx + 1]:
        hs += sign[idx + 1]
    if i > 0 and sig[idx - w]:
        vs += sign[idx - w]
    if i + 1 < h and sig[idx + w]:
        vs += sign[idx + w]
    hs, vs = max(-1, min(1, hs)), max(-1, min(1, vs))
    if hs == 0:
        sc, flip = (1, 1) if vs < 0 else ((1, 0) if vs > 0 else (0, 0))
    else:
        sc = 3 if vs == 0 else (4 if vs == hs else 2)
        flip = 1 if hs < 0 else 0
    negative = 1 if sign[idx] < 0 else 0
    bit = _code(decoding, st, buf, ctx, CTX_SIGN + cc * 5 + sc, negative ^ flip)
    if bit < 0:
        return -1
    if decoding:
        sign[idx] = -1 if bit ^ flip else 1
    return bit


@njit(cache=True, nogil=True)
def reconstruct(
    sig: np.ndarray, sign: np.ndarray, sig_plane: np.ndarray, low_plane: np.ndarray,
    known: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """Signed magnitudes from what was decoded, placed inside each coefficient's interval."""
    count = min(sig.shape[0], sign.shape[0], sig_plane.shape[0], low_plane.shape[0], known.shape[0])
    out = np.zeros(count)
    for idx in range(count):
        if sig[idx]:
            bias = BIAS_SIGNIFICANT if low_plane[idx] == sig_plane[idx] else BIAS_REFINED
            value = known[idx] + bias * (np.int64(1) << low_plane[idx])
            out[idx] = value if sign[idx] > 0 else -value
    return out
