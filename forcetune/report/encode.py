"""Compact text form of a long sampled signal, for the report's interactive plots.

A time history is carried at full resolution (every sample) so that zooming in shows
the samples themselves, yet a demo's few hundred thousand samples per run must fit the
report's size budget.  Each signal is stored as integers on a uniform grid of values:

- where the samples already lie on a grid (an ADC's steps: forcetune's simulator and
  most loggers record integer counts times a scale), on that grid, so the values come
  back exactly (to rounding of the last bit);
- otherwise on 65535 levels over the signal's own range, so the error is at most half a
  level, 1/131070 of the range (well below a 16-bit ADC's step over its full scale).

The integers are differenced (once or twice, whichever compresses better), zig-zag
coded (small magnitudes of either sign become small unsigned numbers), split into byte
planes (the high bytes are mostly zero), deflated (zlib) and written as base64.
NaN samples (gaps) are listed as runs and come back as NaN.  The page decodes it with
the browser's own ``DecompressionStream`` (no library); :func:`unpack` is the same
decoder in Python, for tests.
"""

from __future__ import annotations

import base64
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Levels over a signal's range when its samples are not on a grid.
LEVELS = 65535

#: Largest number of grid steps across a signal stored on its own grid (else 16 bits).
MAX_GRID_STEPS = 2**24

#: A sample is on the grid when within this fraction of a step of a grid point.
GRID_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Packed:
    """A signal in compact form.

    Attributes
    ----------
    n : int
        Samples.
    lo : float
        Value of integer 0 (the smallest sample).
    step : float
        Value of one integer step; a sample is ``lo + step k``.
    exact : bool
        The samples lay on that grid (they come back to rounding of the last bit);
        otherwise each is within ``step / 2``.
    order : int
        Times the integers were differenced (1 or 2).
    data : str
        base64 of the zlib stream of the differenced integers, zig-zag coded to
        little-endian uint32 (``2 d`` for ``d >= 0``, ``-2 d - 1`` below), byte plane by
        byte plane (all lowest bytes first).
    nan : list of (int, int)
        ``(start, length)`` runs of NaN samples.
    """

    n: int
    lo: float
    step: float
    exact: bool
    order: int
    data: str
    nan: list[tuple[int, int]]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready form (the page's decoder reads these keys)."""
        return {
            "n": self.n,
            "lo": self.lo,
            "step": self.step,
            "exact": self.exact,
            "order": self.order,
            "data": self.data,
            "nan": [list(r) for r in self.nan],
        }


def _nan_runs(bad: np.ndarray) -> list[tuple[int, int]]:
    if not bad.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(np.int8), [0]])))
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def grid_step(x: np.ndarray) -> float | None:
    """The step of the uniform grid the finite samples of ``x`` lie on, or ``None``.

    The candidate is the smallest difference between distinct values; it is accepted
    when every sample is within :data:`GRID_TOLERANCE` of a step of it from the
    smallest sample and the range spans at most :data:`MAX_GRID_STEPS` steps.
    """
    v = x[np.isfinite(x)]
    if v.size < 2:
        return None
    u = np.unique(v)
    if u.size < 2:
        return None
    q = float(np.min(np.diff(u)))
    span = (u[-1] - u[0]) / q
    if not q > 0 or span > MAX_GRID_STEPS:
        return None
    k = (v - u[0]) / q
    if np.max(np.abs(k - np.round(k))) > GRID_TOLERANCE:
        return None
    return q


def _planes(d: np.ndarray) -> bytes:
    """Zig-zag coded (0, -1, 1, -2, ... -> 0, 1, 2, 3, ...) uint32 byte planes of ``d``."""
    z = ((d << 1) ^ (d >> 63)).astype("<u4")
    return np.ascontiguousarray(z).view(np.uint8).reshape(-1, 4).T.tobytes()


def pack(x: np.ndarray) -> Packed:
    """The compact form of a signal (see the module docstring).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Samples (NaN for gaps), any unit.

    Returns
    -------
    Packed
    """
    x = np.asarray(x, dtype=float)
    bad = ~np.isfinite(x)
    finite = x[~bad]
    if finite.size == 0:
        lo, step, exact = 0.0, 1.0, True
        k = np.zeros(x.size, dtype=np.int64)
    else:
        lo, hi = float(finite.min()), float(finite.max())
        q = grid_step(x)
        level = (hi - lo) / (LEVELS - 1)
        exact = q is not None
        step = q if exact else (level if level > 0 else 1.0)
        k = np.round((np.where(bad, lo, x) - lo) / step).astype(np.int64)
    best = None
    for order in (1, 2):
        d = k.copy()
        for _ in range(order):
            d = np.diff(d, prepend=0)
        blob = zlib.compress(_planes(d), 6)
        if best is None or len(blob) < len(best[1]):
            best = (order, blob)
    order, blob = best
    return Packed(
        n=int(x.size),
        lo=lo,
        step=float(step),
        exact=bool(exact),
        order=order,
        data=base64.b64encode(blob).decode("ascii"),
        nan=_nan_runs(bad),
    )


def unpack(p: Packed | dict[str, Any]) -> np.ndarray:
    """The samples of a :class:`Packed` signal (or of its JSON form).

    Returns
    -------
    ndarray, shape (n,)
    """
    d = p.to_json() if isinstance(p, Packed) else p
    n = int(d["n"])
    raw = zlib.decompress(base64.b64decode(d["data"]))
    planes = np.frombuffer(raw, dtype=np.uint8).reshape(4, n)
    z = np.ascontiguousarray(planes.T).view("<u4").ravel().astype(np.int64)
    k = ((z >> 1) ^ -(z & 1)).astype(np.float64)
    for _ in range(int(d["order"])):
        k = np.cumsum(k)
    x = d["lo"] + d["step"] * k
    for start, length in d["nan"]:
        x[start : start + length] = np.nan
    return x
