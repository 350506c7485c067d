"""How good a hybrid test was: the RTHS benchmark's evaluation criteria.

Silva, Gomez, Maghareh, Dyke and Spencer, "Benchmark control problem for real-time
hybrid simulation", Mechanical Systems and Signal Processing 135 (2020), score a test
with nine criteria (their evaluation file, ``F4_evaluation.m`` of the public benchmark
code).  On the interface quantity, here the force the actuator applies:

- ``J1``: the tracking delay, the lag maximising the cross-correlation of measured and
  commanded (ms);
- ``J2``: the normalised RMS tracking error, ``std(f - f_des) / std(f_des)``;
- ``J3``: the peak tracking error, ``max |f - f_des| / max |f_des|``;

and on the structure, each storey's (DOF's) displacement against the reference solution
(:mod:`forcetune.hybrid.reference`), the physical storey first:

- ``J4``, ``J5``: normalised RMS and peak error of the physical storey;
- ``J6`` ...: normalised RMS error of each numerical storey in turn, then their peak
  errors (for the benchmark's three storeys: ``J6``, ``J7`` RMS, ``J8``, ``J9`` peak).

Normalised RMS is ``std(error) / std(reference)`` as in the benchmark's file.  ``J2`` and
``J3`` are also given after ``f_des`` is delayed by ``J1`` (what a pure delay does not
explain: :func:`forcetune.verify.tracking.tracking_indices`).  A tuned compensator
delivers the force its designed delay late on purpose, so ``J2`` holds that delay;
what the structure feels is the *coupling error* ``f - f_int``: the applied force against
the interface force the numerical substructure needs at that instant, which delay
compensation is there to remove.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from forcetune.errors import InputError
from forcetune.verify.tracking import TrackingIndices, tracking_indices


@dataclass(frozen=True)
class StoreyError:
    """One storey's displacement against the reference.

    Attributes
    ----------
    label : str
    rms_error : float
        ``std(x - x_ref) / std(x_ref)``.
    peak_error : float
        ``max |x - x_ref| / max |x_ref|``.
    rms_index, peak_index : str
        The benchmark's names of the two (``J4``, ``J5``, ...).
    peak_reference_m : float
    """

    label: str
    rms_error: float
    peak_error: float
    rms_index: str
    peak_index: str
    peak_reference_m: float


@dataclass(frozen=True)
class HybridScores:
    """The evaluation of one hybrid test against one reference.

    Attributes
    ----------
    reference : str
        Which reference (``identified``, ``truth``).
    tracking : TrackingIndices
        ``J1``-``J3`` of ``f`` against ``f_des``.
    coupling_rms_error, coupling_peak_error : float
        ``f - f_int`` normalised by ``f_int`` (std and peak).
    storeys : tuple of StoreyError
        The physical storey first.
    samples : int
        Samples scored.
    """

    reference: str
    tracking: TrackingIndices
    coupling_rms_error: float
    coupling_peak_error: float
    storeys: tuple[StoreyError, ...]
    samples: int

    def indices(self) -> dict[str, float]:
        """``J1`` (ms) ... ``J9`` by the benchmark's names (fractions for J2-J9)."""
        t = self.tracking
        out = {"J1": t.delay_ms, "J2": t.nrms_error, "J3": t.peak_error}
        for s in self.storeys:
            out[s.rms_index] = s.rms_error
            out[s.peak_index] = s.peak_error
        return dict(sorted(out.items(), key=lambda kv: int(kv[0][1:])))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "reference": self.reference,
            "J": self.indices(),
            "J2_aligned": self.tracking.nrms_error_aligned,
            "J3_aligned": self.tracking.peak_error_aligned,
            "tracking": self.tracking.to_dict(),
            "coupling_rms_error": self.coupling_rms_error,
            "coupling_peak_error": self.coupling_peak_error,
            "storeys": [asdict(s) for s in self.storeys],
            "samples": self.samples,
        }


def index_names(n_numerical: int) -> list[tuple[str, str]]:
    """``(rms, peak)`` names of each storey, the physical one first: the benchmark's
    ``J4``/``J5`` for it, then ``J6 ...`` (RMS) and the peak indices after them."""
    names = [("J4", "J5")]
    for j in range(n_numerical):
        names.append((f"J{6 + j}", f"J{6 + n_numerical + j}"))
    return names


def _normalised(x: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    e = x - ref
    s, p = float(np.std(ref)), float(np.max(np.abs(ref)))
    if s == 0 or p == 0:
        return float("nan"), float("nan")
    return float(np.std(e)) / s, float(np.max(np.abs(e))) / p


def score(
    *,
    f: np.ndarray,
    f_des: np.ndarray,
    f_int: np.ndarray,
    displacements: np.ndarray,
    reference: np.ndarray,
    labels: tuple[str, ...],
    sample_rate_hz: float,
    reference_label: str,
) -> HybridScores:
    """Score a hybrid test.

    Parameters
    ----------
    f, f_des, f_int : ndarray, shape (m,)
        Measured force, commanded force and the numerical substructure's interface
        force at each sample, N.
    displacements : ndarray, shape (m, n + 1)
        The test's storey displacements, the physical one (measured ``x_st``) first, m.
    reference : ndarray, shape (>= m, n + 1)
        The reference's (its first ``m`` samples are used).
    labels : tuple of str
        The storeys' names, the physical one first.
    sample_rate_hz : float
    reference_label : str

    Raises
    ------
    InputError
        Too short a test, or mismatched shapes.
    """
    m = int(np.asarray(f).size)
    d = np.asarray(displacements, dtype=float)
    if d.ndim != 2 or d.shape[0] != m or reference.shape[1] != d.shape[1]:
        raise InputError("the test's displacements do not match the reference's storeys")
    if reference.shape[0] < m:
        raise InputError("the reference is shorter than the test")
    tracking = tracking_indices(f, f_des, sample_rate_hz, periodic=False, source="hybrid test")
    c_rms, c_peak = _normalised(np.asarray(f, dtype=float), np.asarray(f_int, dtype=float))
    storeys = []
    for j, (rms_name, peak_name) in enumerate(index_names(d.shape[1] - 1)):
        ref = reference[:m, j]
        rms, peak = _normalised(d[:, j], ref)
        storeys.append(StoreyError(labels[j], rms, peak, rms_name, peak_name,
                                   float(np.max(np.abs(ref)))))  # fmt: skip
    return HybridScores(reference_label, tracking, c_rms, c_peak, tuple(storeys), m)
