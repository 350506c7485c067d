"""Protobuf wire format, decoded with numpy for many messages at once.

Helpers shared by the decoder of forcetune's own ``SignalBlock``
(:mod:`forcetune.logs.mcap.signal_block`) and the bulk decoder of other loggers' protobuf
messages (:mod:`forcetune.logs.payload.protobuf_fields`).
"""

from __future__ import annotations

import numpy as np

# Wire types.
VARINT, I64, LEN, SGROUP, EGROUP, I32 = 0, 1, 2, 3, 4, 5

_U = np.uint64
_HI = _U(0x8080808080808080)
_LO7 = _U(0x7F7F7F7F7F7F7F7F)
#: Bytes read at once for a varint of more than one byte (a varint has at most 10).
_SPAN = 16


def _compact(x: np.ndarray) -> np.ndarray:
    """Join the 7-bit groups of the eight bytes of each word (continuation bits clear):
    byte ``k`` holds bits ``7k .. 7k + 6`` of the result."""
    x = (x & _U(0x007F007F007F007F)) | ((x & _U(0x7F007F007F007F00)) >> _U(1))
    x = (x & _U(0x00003FFF00003FFF)) | ((x & _U(0x3FFF00003FFF0000)) >> _U(2))
    return (x & _U(0x000000000FFFFFFF)) | ((x & _U(0x0FFFFFFF00000000)) >> _U(4))


def _lowest_stop(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each word: the mask of its bytes up to the first one without continuation
    bit, and the number of those bytes (0 when all eight continue)."""
    stop = ~x & _HI
    first = stop & (~stop + _U(1))  # its lowest set bit
    _, e = np.frexp(first.astype(np.float64))  # a power of two: exact; 2**(8n - 1)
    return first | (first - _U(1)), e.astype(np.int64) >> 3


def _varints_slow(raw, pos, width):
    idx = np.minimum(pos[:, None] + np.arange(width), raw.size - 1)
    win = raw[idx].astype(np.uint64)
    more = win >= 0x80
    length = np.argmin(more, axis=1) + 1
    length[more.all(axis=1)] = 0
    keep = np.arange(width) < length[:, None]
    shifts = (7 * np.arange(width)).astype(np.uint64)
    value = np.bitwise_or.reduce(np.where(keep, (win & 0x7F) << shifts, 0), axis=1)
    return value.astype(np.uint64), length


def varints(raw: np.ndarray, pos: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Decode one varint at each of ``pos``; returns (values as uint64, byte lengths).

    A length of 0 marks a varint that does not end within ``width`` bytes (or the buffer).
    One-byte varints (tags, short lengths, small numbers) cost one gather; the others
    are read sixteen bytes at a time as two words and joined with shifts and masks.
    """
    pos = np.asarray(pos, dtype=np.int64)
    size = raw.size
    first = raw[np.minimum(pos, size - 1)]
    value = first.astype(_U)
    length = np.where((first < 0x80) & (pos < size), 1, 0)
    multi = np.flatnonzero((first >= 0x80) & (pos < size))
    if multi.size == 0:
        return value, length
    p = pos[multi]
    near_end = p > size - _SPAN
    if near_end.any():
        v, n = _varints_slow(raw, p[near_end], width)
        value[multi[near_end]], length[multi[near_end]] = v, n
        multi, p = multi[~near_end], p[~near_end]
    if multi.size:
        rows = np.lib.stride_tricks.sliding_window_view(raw, _SPAN)[p]
        words = np.ascontiguousarray(rows).view(_U)  # (k, 2): bytes 0-7, 8-15
        x0, x1 = words[:, 0], words[:, 1]
        mask0, n0 = _lowest_stop(x0)
        v = _compact(x0 & mask0 & _LO7)
        n = n0
        long_ = n0 == 0
        if long_.any():  # 9 or 10 bytes: bits 56-63 come from bytes 8 and 9
            y = x1[long_]
            _, n1 = _lowest_stop(y)
            n1 = np.where((n1 >= 1) & (n1 <= 2), 8 + n1, 0)
            hi = (y & _U(0x7F)) << _U(56)
            hi |= np.where(n1 == 10, (y >> _U(8)) & _U(1), _U(0)) << _U(63)
            v[long_] = _compact(x0[long_] & _LO7) | hi
            n[long_] = n1
        value[multi] = v
        length[multi] = np.where(n <= width, n, 0)
    return value, length
