"""numba kernels of ycbvideo.formats.png_writer (imported only where numba is installed).

Compiled on first use with ``cache=True`` (the machine code is kept in __pycache__ beside this file, or in
numba's user cache where that folder is read-only):

- :func:`paeth_block`: a block of scanlines of an RGB image (with alpha from a background mask) with the
  PNG Paeth filter (PNG specification, section 9.4);
- :func:`deflate_block`: a deflate block (RFC 1951) of literals only with its own dynamic Huffman code: the code lengths (a Huffman tree, limited to 15 bits), the canonical codes (section 3.2.2), the
  block header (section 3.2.7; code lengths without run-length codes) and the bit packing (section 3.1.1:
  bits fill each byte from its least significant end, a Huffman code goes most significant bit first).
"""

from __future__ import annotations

import numba as nb
import numpy as np

MAX_LITERAL_BITS = 15  # deflate's longest literal/length code
MAX_CODE_LENGTH_BITS = 7  # deflate's longest code of the code-length alphabet
#: the order in which a dynamic block's header gives the code-length alphabet's code lengths (RFC 1951 3.2.7)
CODE_LENGTH_ORDER = np.array([16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15], np.int64)
END_OF_BLOCK = 256


@nb.njit(cache=True)
def paeth_block(rgb, background, y0, r, raw):
    """The Paeth-filtered scanlines y0 .. y0 + r - 1 of an image: r x (N + 1) uint8, each row the filter
    type byte 4, then the row's N filtered bytes, as a PNG's IDAT data holds them before deflate.

    The image is ``rgb`` (H x W x 3 uint8, RGB) with, where ``background`` has rows (H x W uint8, 1 marks
    the background), alpha 0 on the background and 255 elsewhere (RGBA: N = 4 W; else RGB: N = 3 W).
    ``raw`` (at least r + 1 rows of N bytes) holds in its row 0 the unfiltered scanline y0 - 1 (zeros
    above the image) and is left holding scanline y0 + r - 1 there, for the next block.
    """
    w = rgb.shape[1]
    bpp = 4 if background.shape[0] > 0 else 3
    for i in range(r):  # the scanlines in PNG's byte order
        y, row = y0 + i, raw[i + 1]
        for x in range(w):
            row[x * bpp] = rgb[y, x, 0]
            row[x * bpp + 1] = rgb[y, x, 1]
            row[x * bpp + 2] = rgb[y, x, 2]
        if bpp == 4:
            for x in range(w):
                row[x * 4 + 3] = 0 if background[y, x] else 255
    filtered = _paeth_rows(raw[: r + 1, : w * 4], 4) if bpp == 4 else _paeth_rows(raw[: r + 1, : w * 3], 3)
    raw[0] = raw[r]
    return filtered


@nb.njit(cache=True)
def _paeth_rows(raw, bpp):
    """Rows 1.. of ``raw`` (R + 1 x N uint8) Paeth-filtered with row 0 as the one above: R x (N + 1) uint8,
    each row led by the type byte 4. The predictor of a byte from its left a, upper b and upper-left c
    neighbours (0 outside the image) is the one of a, b, c nearest to a + b - c, ties to a, then b (PNG
    specification, section 9.4). ``bpp`` is a compile-time constant (``literally``) and the result a fresh
    array: so the compiler vectorises the loop (1.5 against 3-4 ms a 640 x 480 RGBA frame here)."""
    nb.literally(bpp)
    r, n = raw.shape[0] - 1, raw.shape[1]
    out = np.empty((r, n + 1), np.uint8)
    for i in range(r):
        out[i, 0] = 4
        for x in range(min(bpp, n)):  # a = c = 0: the predictor is b
            out[i, x + 1] = raw[i + 1, x] - raw[i, x]
        for x in range(bpp, n):
            a, b, c = np.int16(raw[i + 1, x - bpp]), np.int16(raw[i, x]), np.int16(raw[i, x - bpp])
            pa = abs(b - c)  # |p - a| with p = a + b - c
            pb = abs(a - c)
            pc = abs(a + b - c - c)
            pred = b if pb <= pc else c
            pred = a if (pa <= pb) & (pa <= pc) else pred
            out[i, x + 1] = np.uint8(np.int16(raw[i + 1, x]) - pred)  # modulo 256
    return out


@nb.njit(cache=True)
def literal_counts(data):
    """The count of each byte value in ``data`` (uint8) and 1 for the end-of-block symbol: int64 (257,).
    Four interleaved tables, so that runs of one byte do not wait on each other's increments."""
    part = np.zeros((4, 256), np.int64)
    n = data.shape[0]
    i = 0
    while i + 4 <= n:
        part[0, data[i]] += 1
        part[1, data[i + 1]] += 1
        part[2, data[i + 2]] += 1
        part[3, data[i + 3]] += 1
        i += 4
    for j in range(i, n):
        part[0, data[j]] += 1
    counts = np.ones(END_OF_BLOCK + 1, np.int64)
    for v in range(256):
        counts[v] = part[0, v] + part[1, v] + part[2, v] + part[3, v]
    return counts


@nb.njit(cache=True)
def _tree_depths(freq):
    """Leaf depths of a Huffman tree over the symbols with ``freq`` > 0, 0 for the others (int64 (n,)); a
    lone symbol gets the lowest other symbol as a partner, so that the code is complete (two symbols of one
    bit). Leaves sorted by count and the inner nodes, made in order of weight, form two sorted queues."""
    n = freq.shape[0]
    used = np.flatnonzero(freq > 0)
    if used.shape[0] == 0:
        used = np.array([0, 1], np.int64)
    elif used.shape[0] == 1:
        used = np.sort(np.array([used[0], 1 if used[0] == 0 else 0], np.int64))
    m = used.shape[0]
    order = used[np.argsort(freq[used], kind="mergesort")]
    weight = np.empty(2 * m - 1, np.int64)
    for i in range(m):
        weight[i] = max(freq[order[i]], 1)
    parent = np.empty(2 * m - 1, np.int64)
    leaf, inner = 0, m
    for node in range(m, 2 * m - 1):
        w = 0
        for _ in range(2):  # the two lightest of the queues' heads
            if leaf < m and (inner >= node or weight[leaf] <= weight[inner]):
                parent[leaf] = node
                w += weight[leaf]
                leaf += 1
            else:
                parent[inner] = node
                w += weight[inner]
                inner += 1
        weight[node] = w
    depth = np.zeros(2 * m - 1, np.int64)
    for node in range(2 * m - 3, -1, -1):  # parents come after their children
        depth[node] = depth[parent[node]] + 1
    lengths = np.zeros(n, np.int64)
    for i in range(m):
        lengths[order[i]] = depth[i]
    return lengths


@nb.njit(cache=True)
def huffman_lengths(freq, limit):
    """Code lengths (bits, int64 (n,), 0 unused) of a Huffman code for the symbol counts ``freq`` (n,), none
    longer than ``limit``: while the optimal code is longer, the counts are halved (kept >= 1)."""
    f = freq.copy()
    while True:
        lengths = _tree_depths(f)
        if lengths.max() <= limit:
            return lengths
        for i in range(f.shape[0]):
            if f[i] > 0:
                f[i] = max(f[i] >> 1, 1)


@nb.njit(cache=True)
def canonical_codes(lengths):
    """Deflate's canonical Huffman codes (RFC 1951 3.2.2) for the code ``lengths`` (n,), each bit-reversed
    for the least-significant-bit-first stream: int64 (n,), 0 for unused symbols."""
    bl_count = np.zeros(MAX_LITERAL_BITS + 2, np.int64)
    for n in lengths:
        bl_count[n] += 1
    bl_count[0] = 0
    next_code = np.zeros(MAX_LITERAL_BITS + 2, np.int64)
    code = 0
    for bits in range(1, MAX_LITERAL_BITS + 1):
        code = (code + bl_count[bits - 1]) << 1
        next_code[bits] = code
    codes = np.zeros(lengths.shape[0], np.int64)
    for s in range(lengths.shape[0]):
        n = lengths[s]
        if n:
            c, r = next_code[n], 0
            next_code[n] += 1
            for _ in range(n):
                r = (r << 1) | (c & 1)
                c >>= 1
            codes[s] = r
    return codes


@nb.njit(cache=True)
def block_header(literal_lengths, final):
    """The header of a dynamic-Huffman block whose literal/length code has the 257 ``literal_lengths``
    (literals and the end of block; no length codes) as fields (values int64 (k,), bits int64 (k,)) in the
    order they are sent. The distance code is two codes of one bit: no distances are used, and zlib writes
    the same (some inflaters refuse an empty distance code)."""
    lengths = np.empty(literal_lengths.shape[0] + 2, np.int64)
    lengths[:-2] = literal_lengths
    lengths[-2:] = 1
    cl_counts = np.zeros(CODE_LENGTH_ORDER.shape[0], np.int64)
    for n in lengths:
        cl_counts[n] += 1
    cl_lengths = huffman_lengths(cl_counts, MAX_CODE_LENGTH_BITS)
    cl_codes = canonical_codes(cl_lengths)
    hclen = 4
    for i in range(CODE_LENGTH_ORDER.shape[0]):
        if cl_lengths[CODE_LENGTH_ORDER[i]]:
            hclen = max(hclen, i + 1)
    k = 5 + hclen + lengths.shape[0]
    values = np.empty(k, np.int64)
    bits = np.empty(k, np.int64)
    values[:5] = (1 if final else 0, 2, literal_lengths.shape[0] - 257, 2 - 1, hclen - 4)
    bits[:5] = (1, 2, 5, 5, 4)  # BFINAL, BTYPE (2: dynamic), HLIT, HDIST, HCLEN
    for i in range(hclen):
        values[5 + i] = cl_lengths[CODE_LENGTH_ORDER[i]]
        bits[5 + i] = 3
    for i in range(lengths.shape[0]):
        values[5 + hclen + i] = cl_codes[lengths[i]]
        bits[5 + hclen + i] = cl_lengths[lengths[i]]
    return values, bits


@nb.njit(cache=True, inline="always")
def _put_bits(out, pos, acc, nbits, value, bits):
    """Append the low ``bits`` bits of ``value`` to the bit buffer ``acc`` (uint64 holding ``nbits`` bits;
    nbits + bits <= 64) and move its whole bytes to out[pos:]; returns the new (pos, acc, nbits < 8)."""
    acc |= np.uint64(value) << np.uint64(nbits)
    nbits += bits
    while nbits >= 8:
        out[pos] = acc & np.uint64(255)
        pos += 1
        acc >>= np.uint64(8)
        nbits -= 8
    return pos, acc, nbits


@nb.njit(cache=True)
def _put_literals(data, codes, lengths, out, pos, acc, nbits):
    """Append each byte v of ``data`` as codes[v] of lengths[v] bits (bit-reversed codes, at most 15 bits)
    to the bit buffer ``acc`` (uint64 holding ``nbits`` < 8 bits), moving 4 whole bytes to out[pos:] whenever
    32 bits are held; returns the new (pos, acc, nbits < 32). One table of code | length << 32 per byte
    value, two bytes per test: 31 + 2 x 15 bits fit the buffer."""
    table = np.empty(256, np.uint64)
    for v in range(256):
        table[v] = np.uint64(codes[v]) | (np.uint64(lengths[v]) << np.uint64(32))
    low, n32, n = np.uint64(0xFFFFFFFF), np.uint64(32), np.uint64(nbits)
    i = 0
    while i < data.shape[0]:
        e = table[data[i]]
        acc |= (e & low) << n
        n += e >> n32
        if i + 1 < data.shape[0]:
            e = table[data[i + 1]]
            acc |= (e & low) << n
            n += e >> n32
        i += 2
        if n >= n32:
            out[pos] = acc & np.uint64(255)
            out[pos + 1] = (acc >> np.uint64(8)) & np.uint64(255)
            out[pos + 2] = (acc >> np.uint64(16)) & np.uint64(255)
            out[pos + 3] = (acc >> np.uint64(24)) & np.uint64(255)
            pos += 4
            acc >>= n32
            n -= n32
    return pos, acc, np.int64(n)


@nb.njit(cache=True)
def deflate_block(data, final, out, state):
    """Append ``data`` (uint8) to the deflate stream in ``out`` (uint8, room for 2 x data.size + 256 more
    bytes: a literal takes at most 15 bits, a header at most 1,870) as one dynamic-Huffman block of
    literals; ``final``: the stream's last block, its last byte padded with zero bits. ``state`` (uint64 (3,):
    bytes written, the bit buffer, its bit count < 8; zeros for a new stream) is updated."""
    pos, acc, nbits = np.int64(state[0]), state[1], np.int64(state[2])
    counts = literal_counts(data)
    lengths = huffman_lengths(counts, MAX_LITERAL_BITS)
    codes = canonical_codes(lengths)
    values, bits = block_header(lengths, final)
    for k in range(values.shape[0]):
        pos, acc, nbits = _put_bits(out, pos, acc, nbits, values[k], bits[k])
    pos, acc, nbits = _put_literals(data, codes, lengths, out, pos, acc, nbits)
    pos, acc, nbits = _put_bits(out, pos, acc, nbits, codes[END_OF_BLOCK], lengths[END_OF_BLOCK])
    if final and nbits > 0:
        out[pos] = acc & np.uint64(255)
        pos, acc, nbits = pos + 1, np.uint64(0), 0
    state[0], state[1], state[2] = pos, acc, nbits
