"""The rigs a robust design is asked to work on, as frequency responses on one grid.

A design is computed on the identified rig and on the rigs it may become
(:mod:`forcetune.compensator.drift`).  Each rig ("plant") is, at every frequency of the
grid, its inner loop ``IL = x_p / x_cmd``, its structure ``S = x_st / f`` and its spring
``k_lc``; what the compensator sees of it are

    H_x = x_st / x_cmd = IL k_lc S / (1 + k_lc S),
    H_f = f / x_cmd    = IL k_lc / (1 + k_lc S).

The grid (:func:`design_grid`) is the measured lines of the band, points between them
around the structure's resonances (:func:`~forcetune.compensator.band.between_lines`),
and a logarithmic grid outside the band up to 0.98 of Nyquist.  Inside the band the
inner loop is the *measured* FRF (with its load pair and whatever no model holds);
outside it the best identified model.

The plants (:func:`plant_set`): the nominal rig; the corners of the stated drift ranges
(every corner of the inner-loop changes with every corner of the structure changes: on a
day of testing they come together), on which the design must track within its robust
spec; and the same corners at
:attr:`~forcetune.compensator.drift.DriftRanges.stability_factor` times the ranges, on
which it must stay stable with a margin.  The structure ranges are widened to
2.5 standard deviations of the identified parameters where those are larger, so the
identification's own uncertainty is covered too.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from forcetune.compensator.band import band_lines, between_lines
from forcetune.compensator.drift import (
    DriftRanges,
    load_pair_change,
    vary_inner_loop,
    vary_structure,
)
from forcetune.compensator.uncertainty import delay_std
from forcetune.sysid.model import IdentifiedModel, InnerLoopModel

#: Points of the logarithmic grid above the band (to 0.98 Nyquist) and below it.
POINTS_ABOVE = 300
POINTS_BELOW = 8
#: The structure ranges cover at least this many standard deviations of the fit.
COVERAGE_SIGMAS = 2.5

ROLES = ("nominal", "stated", "twice")


@dataclass(frozen=True, eq=False)
class DesignGrid:
    """Frequencies of a design and the inner loop there.

    Attributes
    ----------
    f_hz : ndarray, shape (F,)
        Sorted frequencies, Hz.
    in_band : ndarray of bool, shape (F,)
        Inside the tracking band.
    is_line : ndarray of bool, shape (F,)
        A measured line (the rest are between lines or outside the band).
    inner_loop : ndarray of complex, shape (F,)
        Measured inside the band (interpolated between lines), the model outside.
    sample_rate_hz : float
        Compensator rate, Hz.
    reference : InnerLoopModel
        The model used outside the band.
    """

    f_hz: np.ndarray
    in_band: np.ndarray
    is_line: np.ndarray
    inner_loop: np.ndarray
    sample_rate_hz: float
    reference: InnerLoopModel

    @property
    def band_hz(self) -> tuple[float, float]:
        """First and last frequency of the band, Hz."""
        f = self.f_hz[self.in_band]
        return float(f[0]), float(f[-1])

    @property
    def above_band(self) -> np.ndarray:
        """Frequencies above the band (where command and noise gains are limited)."""
        return self.f_hz > self.band_hz[1]


def design_grid(
    model: IdentifiedModel,
    band_hz: tuple[float, float] | None,
    sample_rate_hz: float,
    reference: InnerLoopModel,
    source: str = "model",
) -> tuple[DesignGrid, list[str]]:
    """The grid of a design over ``band_hz`` (default the model's band).

    Returns
    -------
    (DesignGrid, list of str)
        The grid and notes for the user (e.g. no measured inner-loop FRF).
    """
    fs = float(sample_rate_hz)
    f, il, notes = band_lines(model, band_hz, fs, source)
    lines = f.copy()
    if model.frf.get("inner_loop") is not None:
        f, il = between_lines(model, f, il)
    lo, hi = float(f[0]), float(f[-1])
    above = np.geomspace(hi * 1.02, 0.98 * fs / 2, POINTS_ABOVE)
    below = np.geomspace(min(0.01, 0.1 * lo), 0.95 * lo, POINTS_BELOW) if lo > 0.02 else []
    out = np.concatenate([below, above])
    f_all = np.concatenate([f, out])
    il_all = np.concatenate([il, reference.response(out)])
    order = np.argsort(f_all)
    in_band = np.concatenate([np.ones(f.size, bool), np.zeros(out.size, bool)])[order]
    f_all = f_all[order]
    return (
        DesignGrid(
            f_hz=f_all,
            in_band=in_band,
            is_line=np.isin(f_all, lines),
            inner_loop=il_all[order],
            sample_rate_hz=fs,
            reference=reference,
        ),
        notes,
    )


@dataclass(frozen=True, eq=False)
class PlantSet:
    """Rigs on one grid.

    Attributes
    ----------
    grid : DesignGrid
    inner_loop : ndarray of complex, shape (P, F)
        ``x_p / x_cmd`` of each rig.
    compliance : ndarray of complex, shape (P, F)
        ``x_st / f`` of each rig's structure, m/N.
    k_lc : ndarray, shape (P,)
        Each rig's spring, N/m.
    roles : tuple of str
        ``nominal`` (the identified rig, first), ``stated`` (inside the drift ranges:
        track within the robust spec) or ``twice`` (inside the stability ranges: stay
        stable with a margin).
    labels : tuple of str
        What each rig is, for people.
    drift : DriftRanges
        The ranges actually used (structure ranges widened to the fit's uncertainty).
    left_out : tuple of str
        Inner-loop corners left out because the rig's own position loop is unstable there.
    """

    grid: DesignGrid
    inner_loop: np.ndarray
    compliance: np.ndarray
    k_lc: np.ndarray
    roles: tuple[str, ...]
    labels: tuple[str, ...]
    drift: DriftRanges
    left_out: tuple[str, ...] = ()

    @property
    def size(self) -> int:
        """Number of rigs."""
        return len(self.roles)

    @functools.cached_property
    def x_st_per_x_cmd(self) -> np.ndarray:
        """``H_x = x_st / x_cmd``, shape (P, F)."""
        ks = self.k_lc[:, None] * self.compliance
        return self.inner_loop * ks / (1 + ks)

    @functools.cached_property
    def force_per_x_cmd(self) -> np.ndarray:
        """``H_f = f / x_cmd``, shape (P, F), N/m."""
        ks = self.k_lc[:, None] * self.compliance
        return self.inner_loop * self.k_lc[:, None] / (1 + ks)

    def indices(self, role: str) -> np.ndarray:
        """Indices of the rigs of one role."""
        return np.array([i for i, r in enumerate(self.roles) if r == role], dtype=int)


def covered_drift(model: IdentifiedModel, drift: DriftRanges) -> DriftRanges:
    """``drift`` with its structure and delay ranges widened to the fit's uncertainty.

    Each range is at least :data:`COVERAGE_SIGMAS` relative standard deviations of the
    identified parameter (the covariance of the model), so that the rigs the design must
    work on include every rig the identification could not tell from the nominal one.
    ``k_lc`` is left as given: it is identified to a few hundredths of a per cent, far
    below anything a design notices.
    """
    import dataclasses

    cap = coverage_cap(drift)

    def widen(name: str, value: float) -> float:
        rel = _relative_std(model, name)
        return max(value, min(COVERAGE_SIGMAS * rel, cap)) if math.isfinite(rel) else value

    tau_std = delay_std(model)
    return dataclasses.replace(
        drift,
        k_st=widen("k_st", drift.k_st),
        m_st=widen("m_st", drift.m_st),
        c_st=widen("c_st", drift.c_st),
        transport_delay_s=max(
            drift.transport_delay_s, COVERAGE_SIGMAS * tau_std if math.isfinite(tau_std) else 0.0
        ),
    )


def coverage_cap(drift: DriftRanges) -> float:
    """The widest a structure range is widened to: 90 % of what keeps it under 100 % at the
    stability factor (0.45 at the default factor 2), so that every rig designed for exists."""
    return 0.9 / drift.stability_factor


def _relative_std(model: IdentifiedModel, name: str) -> float:
    st = model.structure
    return st.std.get(name, 0.0) / abs(getattr(st, name))


def coverage_shortfalls(model: IdentifiedModel, drift: DriftRanges) -> list[str]:
    """Warnings for the structure parameters identified too loosely for the ranges to cover
    :data:`COVERAGE_SIGMAS` standard deviations of them (their range stops at
    :func:`coverage_cap`), with the remedy: a test that identifies them better."""
    cap = coverage_cap(drift)
    out = []
    for name in ("k_st", "m_st", "c_st"):
        rel = _relative_std(model, name)
        if math.isfinite(rel) and COVERAGE_SIGMAS * rel > cap and getattr(drift, name) < cap:
            out.append(
                f"the identification leaves {name} uncertain by +-{100 * rel:.3g} % (one"
                f" standard deviation): the design covers +-{100 * cap:.3g} % of it, not the"
                f" {COVERAGE_SIGMAS:g} standard deviations it covers elsewhere; identify from a"
                " longer or stronger position test (more --periods, a larger --peak) before"
                " trusting its robustness"
            )
    return out


def actuator_load_path(model: IdentifiedModel, f_hz: np.ndarray) -> np.ndarray | None:
    """``H_l`` of the model's actuator where it fits the data (None otherwise)."""
    act = getattr(model, "actuator", None)
    if act is None or (act.quality is not None and act.quality.fits_data is False):
        return None
    return act.load_path(f_hz)


def plant_set(
    model: IdentifiedModel,
    grid: DesignGrid,
    drift: DriftRanges,
    inner_loop_runs: Callable[[np.ndarray], np.ndarray] | None = None,
) -> PlantSet:
    """The nominal rig, the stated-range corners and the stability-range corners.

    Where the model has an actuator model that fits, a corner's structure moves the inner
    loop's load pair as the physics says (:func:`~forcetune.compensator.drift.load_pair_change`);
    without one the measured inner loop is kept for every structure.

    Parameters
    ----------
    model : IdentifiedModel
    grid : DesignGrid
    drift : DriftRanges
    inner_loop_runs : callable, optional
        ``inner_loop_runs(changes)`` with ``changes`` of shape (C, 3) returns, per change,
        whether the rig's own position loop stays stable
        (:func:`~forcetune.compensator.stability.inner_loop_stays_stable`); the corners
        where it does not are left out (no compensator can be asked to run them) and named
        in :attr:`PlantSet.left_out`.
    """
    st, k_lc = model.structure, model.compliance.k_lc
    drift = covered_drift(model, drift)
    f = grid.f_hz
    h_l = actuator_load_path(model, f)
    nominal_s = vary_structure(st.m_st, st.c_st, st.k_st, f, np.zeros((1, 3)))[0]
    il, comp, kk, roles, labels = [grid.inner_loop], [nominal_s], [k_lc], ["nominal"], ["nominal"]
    left_out: list[str] = []

    def add(role: str, factor: float) -> None:
        il_corners = drift.inner_loop_corners(factor)
        st_corners = drift.structure_corners(factor)
        if not len(il_corners):
            il_corners = np.zeros((1, 3))
        if not len(st_corners):
            st_corners = np.zeros((1, 3))
        if not (np.any(il_corners) or np.any(st_corners)):
            return
        if inner_loop_runs is not None and np.any(il_corners):
            runs = np.asarray(inner_loop_runs(il_corners), dtype=bool)
            left_out.extend(_label(c, np.zeros(3)) for c in il_corners[~runs])
            il_corners = il_corners[runs]
            if not len(il_corners):
                return
        # Every inner-loop corner with every structure corner: the drifts come together.
        st_c = vary_structure(st.m_st, st.c_st, st.k_st, f, st_corners)
        mck = np.column_stack(
            [st.m_st * (1 + st_corners[:, 0]), st.c_st * (1 + st_corners[:, 2]),
             st.k_st * (1 + st_corners[:, 1]), np.full(len(st_corners), k_lc)]
        )  # fmt: skip
        carried = grid.inner_loop[None, :] * load_pair_change(
            h_l, f, (st.m_st, st.c_st, st.k_st, k_lc), mck
        )
        for ilc in il_corners:
            for j, stc in enumerate(st_corners):
                il.append(vary_inner_loop(carried[j], f, drift.valve_hz, ilc[None, :])[0])
                comp.append(st_c[j])
                kk.append(k_lc)
                roles.append(role)
                labels.append(_label(ilc, stc))
        if drift.k_lc:
            for sign in (-1.0, 1.0):
                k_new = k_lc * (1 + sign * factor * drift.k_lc)
                il.append(
                    grid.inner_loop
                    * load_pair_change(
                        h_l, f, (st.m_st, st.c_st, st.k_st, k_lc),
                        [(st.m_st, st.c_st, st.k_st, k_new)],
                    )[0]
                )  # fmt: skip
                comp.append(nominal_s)
                kk.append(k_new)
                roles.append(role)
                labels.append(f"k_LC {100 * sign * factor * drift.k_lc:+.3g} %")

    add("stated", 1.0)
    add("twice", drift.stability_factor)
    return PlantSet(
        grid=grid,
        inner_loop=np.vstack(il),
        compliance=np.vstack(comp),
        k_lc=np.asarray(kk, dtype=float),
        roles=tuple(roles),
        labels=tuple(labels),
        drift=drift,
        left_out=tuple(left_out),
    )


def _label(il_change: np.ndarray, st_change: np.ndarray) -> str:
    """What a corner rig is, for people (the changes that are not zero)."""
    parts = []
    for name, v, unit, scale in (
        ("valve bandwidth", il_change[0], "%", 100),
        ("transport delay", il_change[1], "ms", 1e3),
        ("loop gain", il_change[2], "%", 100),
        ("m_st", st_change[0], "%", 100),
        ("k_st", st_change[1], "%", 100),
        ("c_st", st_change[2], "%", 100),
    ):
        if v:
            parts.append(f"{name} {scale * v:+.3g} {unit}")
    return ", ".join(parts)
