"""When to stop iterating a drive.

After each measured run, the in-band error ``e`` (the part of J2 from DC to the band's
top, :mod:`forcetune.drive.force_error`) is compared with the noise floor ``n`` in the
band and with the earlier runs.  The drive's own error is what the noise does not
explain, ``e_d = sqrt(max(e^2 - n^2, 0))`` (the noise estimate comes from thousands of
DFT bins above the band, and the in-band noise power over a record of a minute from
about a thousand, so ``e_d`` is resolved down to about a fifth of ``n``):

* **converged**: ``e_d <= CONVERGED_FRACTION n``: the drive's own error is well below the
  noise, and no measurement can show a further improvement;
* **worse**: ``e^2 > e_best^2 + n^2``: worse than the best run by more than the noise;
  the next drive is made again from the drive before, with half the gain (**retry**);
  after a retry that is worse again, stop;
* **stalled**: ``e_d > (1 - MIN_IMPROVEMENT) e_d,previous``: the error no longer falls;
* otherwise **continue**.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

#: Smallest relative fall of the drive's own in-band error from one run to the next that
#: counts as progress.
MIN_IMPROVEMENT = 0.10
#: The drive's own error, as a fraction of the noise floor, below which it has converged.
CONVERGED_FRACTION = 0.5
ACTIONS = ("continue", "retry", "stop")


@dataclass(frozen=True)
class Verdict:
    """What to do after a run.

    Attributes
    ----------
    action : {"continue", "retry", "stop"}
    reason : str
        ``first run``, ``improving``, ``converged``, ``worse``, ``stalled``.
    message : str
        One line for people.
    best_iteration : int
        The run with the smallest in-band error so far.
    """

    action: str
    reason: str
    message: str
    best_iteration: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def _pct(x: float) -> str:
    return f"{100 * x:.3g} %"


def own_error(run: dict[str, Any]) -> float:
    """``e_d``: the in-band error the noise floor does not explain."""
    e = float(run["J2_in_band"])
    n = run.get("noise_floor_in_band")
    n = float(n) if n is not None else 0.0
    return math.sqrt(max(e * e - n * n, 0.0))


def judge(runs: list[dict[str, Any]]) -> Verdict:
    """The verdict after the last of ``runs``.

    Parameters
    ----------
    runs : list of dict
        Every measured run so far, in order, each with ``iteration``, ``J2_in_band``,
        ``noise_floor_in_band`` (may be None) and ``retry`` (its drive was a retry).
    """
    last = runs[-1]
    e, k = float(last["J2_in_band"]), int(last["iteration"])
    n = last.get("noise_floor_in_band")
    n = float(n) if n is not None else 0.0
    best = min(runs, key=lambda r: float(r["J2_in_band"]))
    b, e_best = int(best["iteration"]), float(best["J2_in_band"])
    e_d = own_error(last)
    if e_d <= CONVERGED_FRACTION * n:
        return Verdict(
            "stop", "converged",
            f"converged: the in-band error {_pct(e)} is the noise (floor {_pct(n)}) and"
            f" {_pct(e_d)} of the drive's own; no run can show a further improvement",
            b,
        )  # fmt: skip
    if len(runs) == 1:
        return Verdict("continue", "first run", f"in-band error {_pct(e)}; iterating", b)
    prev, prev_d = float(runs[-2]["J2_in_band"]), own_error(runs[-2])
    if e**2 > e_best**2 + n**2:
        if last.get("retry"):
            return Verdict(
                "stop", "worse",
                f"stopped: worse again after halving the gain ({_pct(e)} against {_pct(e_best)}"
                f" at iteration {b}); keep the drive of iteration {b}",
                b,
            )  # fmt: skip
        return Verdict(
            "retry", "worse",
            f"iteration {k} is worse than iteration {b} by more than the noise ({_pct(e)}"
            f" against {_pct(e_best)}): the next drive steps back with half the gain",
            b,
        )  # fmt: skip
    if e_d > (1 - MIN_IMPROVEMENT) * prev_d:
        return Verdict(
            "stop", "stalled",
            f"stopped: the in-band error no longer falls ({_pct(prev)} -> {_pct(e)}, noise floor"
            f" {_pct(n)}); keep the drive of iteration {b}",
            b,
        )  # fmt: skip
    return Verdict(
        "continue", "improving", f"in-band error {_pct(prev)} -> {_pct(e)}; iterating", b
    )
