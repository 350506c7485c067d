"""Protobuf wire format, decoded with numpy for many messages at once.

Helpers shared by the decoder of forcetune's own ``SignalBlock``
(:mod:`forcetune.logs.signal_block`) and the bulk decoder of other loggers' protobuf
messages (:mod:`forcetune.logs.protobuf_fields`).
"""

from __future__ import annotations

import numpy as np

# Wire types.
VARINT, I64, LEN, SGROUP, EGROUP, I32 = 0, 1, 2, 3, 4, 5


def varints(raw: np.ndarray, pos: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Decode one varint at each of ``pos``; returns (values as uint64, byte lengths).

    A length of 0 marks a varint that does not end within ``width`` bytes (or the buffer).
    """
    idx = np.minimum(pos[:, None] + np.arange(width), raw.size - 1)
    win = raw[idx].astype(np.uint64)
    more = win >= 0x80
    length = np.argmin(more, axis=1) + 1
    length[more.all(axis=1)] = 0
    keep = np.arange(width) < length[:, None]
    shifts = (7 * np.arange(width)).astype(np.uint64)
    value = np.bitwise_or.reduce(np.where(keep, (win & 0x7F) << shifts, 0), axis=1)
    return value.astype(np.uint64), length
