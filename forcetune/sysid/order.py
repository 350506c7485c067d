"""Model order from the data: the description length, and when a larger model is worth fitting.

The fits of :mod:`forcetune.sysid` minimise a weighted cost ``V = sum_k |e_k|^2 / v_k``
over ``L`` lines (``e_k`` a complex residual, ``v_k`` its noise variance: ``V`` is the
negative log-likelihood up to a constant).  Among candidate models the one with the
smallest description length

    V + n log(2 L)

is kept (``n`` parameters, ``2 L`` real data).  For a model that holds the data, ``V`` has
the mean ``L - n / 2`` and a standard deviation of about ``sqrt(L)``: it cannot be brought
much below that noise floor.  So a model with ``dn`` more parameters than the best one so
far can only win if the best one's cost exceeds the floor by more than ``dn log(2 L)``,
and it is worth fitting only if that excess is also more than the noise floor's own
scatter (two standard deviations): :func:`worth_fitting`.
"""

from __future__ import annotations

import math


def description_length(cost: float, n_parameters: int, n_lines: int) -> float:
    """``cost + n log(2 L)``."""
    return float(cost + n_parameters * math.log(2 * n_lines))


def worth_fitting(cost: float, noise_floor: float, extra_parameters: int, n_lines: int) -> bool:
    """Whether a model with ``extra_parameters`` more could beat a fit of ``cost``.

    Parameters
    ----------
    cost : float
        The best fit's weighted cost.
    noise_floor : float
        The cost noise alone would give the larger model (its expected cost if it held
        the data exactly).
    extra_parameters : int
    n_lines : int
        ``L``.
    """
    if extra_parameters <= 0:
        return True
    excess = cost - noise_floor
    scatter = 2.0 * math.sqrt(max(noise_floor, 1.0))
    return excess > extra_parameters * math.log(2 * n_lines) + scatter
