"""Where the record sits in a drive, and the fades around it.

A drive is the record with room on either side::

    | lead            | record                       | tail                     |
    | fade-in | quiet | f_des                        | free decay       | fade  |

* the lead lets the non-causal inverse (an advance of the inner loop's delay, the
  zero-phase roll-off) start from rest; the command fades in over its first half;
* the tail keeps the force at zero while the structure rings down after the record
  (a lightly damped structure keeps moving for ``1 / (zeta w_n)`` seconds per e-fold,
  and the piston must follow it to push nothing); the command fades out over its last
  ``fade`` seconds;
* the FFT length adds a pad after the drive in which whatever the ring-down and the
  fade leave decays by :data:`PAD_DECAY` before it wraps round into the lead.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.fft import next_fast_len

from forcetune.errors import InputError

#: The tail, by default, lasts until the structure's free vibration is this fraction of
#: where it started.
TAIL_DECAY = 0.01
#: Decay of the slowest mode over the computational pad.
PAD_DECAY = 1e-4
#: Bounds of the automatic tail, s.
TAIL_RANGE_S = (2.0, 60.0)
DEFAULT_LEAD_S = 1.0
DEFAULT_FADE_S = 2.0


def _raised_cosine(n: int) -> np.ndarray:
    """``0.5 (1 - cos(pi k / n))``, ``k = 0 ... n - 1``: from 0 towards 1."""
    return 0.5 * (1 - np.cos(np.pi * np.arange(n) / n)) if n > 0 else np.zeros(0)


@dataclass(frozen=True)
class DriveLayout:
    """Sample counts of a drive's parts (see the module docstring).

    Attributes
    ----------
    sample_rate_hz : float
    lead, record, tail : int
        Samples before, of and after the record.
    fade : int
        Samples of the command's fade-out, at the end of the tail.
    fade_in : int
        Samples of the command's fade-in, at the start of the lead.
    n_fft : int
        FFT length (drive plus pad).
    """

    sample_rate_hz: float
    lead: int
    record: int
    tail: int
    fade: int
    fade_in: int
    n_fft: int

    @property
    def samples(self) -> int:
        """Length of the drive."""
        return self.lead + self.record + self.tail

    @property
    def record_slice(self) -> slice:
        """The record's samples within the drive."""
        return slice(self.lead, self.lead + self.record)

    def command_window(self) -> np.ndarray:
        """Fades of the command: 0 -> 1 over the fade-in, 1 -> 0 over the fade, shape (samples,)."""
        w = np.ones(self.samples)
        w[: self.fade_in] = _raised_cosine(self.fade_in)
        if self.fade:
            w[self.samples - self.fade :] = _raised_cosine(self.fade)[::-1]
        return w

    def error_window(self) -> np.ndarray:
        """Weight of the force error an iteration corrects, shape (samples,).

        0 while the command fades in, rising to 1 at the record's start, 1 through the
        record and the free decay, falling to 0 over the fade-out.
        """
        w = np.zeros(self.samples)
        rise = self.lead - self.fade_in
        w[self.fade_in : self.lead] = _raised_cosine(rise)
        w[self.lead :] = 1.0
        if self.fade:
            w[self.samples - self.fade :] = _raised_cosine(self.fade)[::-1]
        return w

    def target(self, f_des: np.ndarray) -> np.ndarray:
        """The desired force over the drive: ``f_des`` in the record, zero elsewhere."""
        out = np.zeros(self.samples)
        out[self.record_slice] = f_des
        return out

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary, in seconds and samples."""
        fs = self.sample_rate_hz
        return {
            **asdict(self),
            "samples": self.samples,
            "lead_s": self.lead / fs,
            "record_s": self.record / fs,
            "tail_s": self.tail / fs,
            "fade_s": self.fade / fs,
            "fade_in_s": self.fade_in / fs,
            "record_start_s": self.lead / fs,
            "duration_s": self.samples / fs,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DriveLayout:
        """Inverse of :meth:`describe` (its sample counts)."""
        return cls(
            float(d["sample_rate_hz"]),
            *(int(d[k]) for k in ("lead", "record", "tail", "fade", "fade_in", "n_fft")),
        )


def decay_rate(structure_c: float, structure_m: float) -> float:
    """Decay rate of a structure's free vibration, ``c / (2 m) = zeta w_n``, 1/s."""
    return structure_c / (2.0 * structure_m)


def drive_layout(
    sample_rate_hz: float,
    record: int,
    slowest_decay_per_s: float,
    *,
    lead_s: float = DEFAULT_LEAD_S,
    tail_s: float | None = None,
    fade_s: float = DEFAULT_FADE_S,
) -> DriveLayout:
    """The layout of a drive for a record of ``record`` samples.

    Parameters
    ----------
    sample_rate_hz : float
    record : int
    slowest_decay_per_s : float
        Decay rate of the slowest mode of the response, 1/s (e.g. :func:`decay_rate`).
    lead_s : float
        Lead before the record, s (the command fades in over its first half).
    tail_s : float, optional
        Tail after the record, s, fade included; default: until the free vibration has
        decayed to :data:`TAIL_DECAY` (within :data:`TAIL_RANGE_S`), plus the fade.
    fade_s : float
        Fade-out of the command at the end of the tail, s.

    Raises
    ------
    InputError
        Negative or non-finite times, a lead under two samples, a tail shorter than its
        fade.
    """
    fs = float(sample_rate_hz)
    for name, v in (("lead", lead_s), ("fade", fade_s)):
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"{name} must be a non-negative time, got {v!r} s")
    if not (math.isfinite(slowest_decay_per_s) and slowest_decay_per_s > 0):
        raise InputError(f"decay rate must be positive, got {slowest_decay_per_s!r} 1/s")
    lead, fade = round(lead_s * fs), round(fade_s * fs)
    if lead < 2:
        raise InputError(f"a lead of {lead_s:g} s is too short (two samples at least)")
    if tail_s is None:
        ring = math.log(1 / TAIL_DECAY) / slowest_decay_per_s
        ring = min(max(ring, TAIL_RANGE_S[0]), TAIL_RANGE_S[1])
        tail = round(ring * fs) + fade
    else:
        if not (math.isfinite(tail_s) and tail_s >= 0):
            raise InputError(f"tail must be a non-negative time, got {tail_s!r} s")
        tail = round(tail_s * fs)
        if tail < fade:
            raise InputError(f"the tail ({tail_s:g} s) is shorter than its fade ({fade_s:g} s)")
    pad_s = max(1.0, math.log(1 / PAD_DECAY) / slowest_decay_per_s)
    n = lead + record + tail
    return DriveLayout(
        fs, lead, record, tail, fade, lead // 2, next_fast_len(n + round(pad_s * fs), real=True)
    )
