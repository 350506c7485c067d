"""Robust synthesis of the compensator's filters on a set of rigs, by convex programs.

The compensator ``x_cmd = G_r f_des + G_y x_st (+ G_f f)`` closes a loop through each rig
(:mod:`forcetune.compensator.plant_set`); in the negative-feedback convention its loop
transfer function and tracking are

    1 + L = 1 - G_y H_x - G_f H_f,        f / f_des = H_f G_r / (1 + L),

and ``e = f/f_des exp(j w tau_d) - 1`` is the tracking error against a designed delay
``tau_d``.  With every filter linear in its parameters
(:mod:`forcetune.compensator.filter_basis`), ``1 + L`` and the numerator
``N = H_f G_r exp(j w tau_d) - (1 + L)`` of ``e = N / (1 + L)`` are affine in them.
The design asks, at every frequency of the grid and for every rig:

* stability with a modulus margin ``|1 + L| >= m`` (``m`` by the rig's role: nominal,
  inside the stated drift ranges, inside twice them), from DC to Nyquist;
* tracking ``max(|Re e| / tol_mag, |Im e| / tol_phase) <= sqrt(gamma)`` over the band:
  the real part of ``e`` is the magnitude error and its imaginary part the phase error
  (radians) to first order, so this is the spec's box; the nominal rig against the spec,
  the drifted rigs against the robust spec;
* above the band, a command gain ``|k_lc G_r / (1 + L)| <= g_max`` (the closed-loop
  command per newton, in units of ``1/k_lc``) and noise gains
  ``|G_y / (1 + L)|, |k_lc G_f / (1 + L)| <= n_max`` on the sensors' noise.

These are not convex in the parameters (``|1 + L|`` is bounded from below, and ``e`` is a
ratio), but they are inner-approximated by convex ones around a current loop ``c``
(Karimi and Kammer's frequency-domain method; Karimi, Nicoletti and Zhu, "Robust H-infinity
controller design using frequency-domain data via convex optimization", 2018):
``|1 + L| >= Re((1 + L) conj(c)) / |c|`` (a linear constraint), and
``|1 + L|^2 >= 2 Re((1 + L) conj(c)) - |c|^2`` makes ``|W N|^2 <= gamma (2 Re(...) - |c|^2)``
a pair of rotated second-order cones (one for each part of ``N``, rotated by ``conj(c) /
|c|``, which is ``e |1 + L|`` exactly at the current point and to first order near it).  Each program's solution satisfies the true constraints,
and the current point is feasible for the next program, so the sequence improves
monotonically.  If ``Re((1 + L) conj(c)) > 0`` at every frequency, ``1 + L`` winds around
the origin as ``c`` does: starting from the open loop (``G_y = G_f = 0``, ``c = 1``), every
iterate is stable on every rig of the set (the rigs and the filters are stable).  The
grid is finite, so the design's stability is checked afterwards on state-space models
(:mod:`forcetune.compensator.stability`) before anything is written.

Two phases: first the worst drifted rig's tracking is minimised (the robust fraction);
once it is within the robust spec (or no longer improves), the nominal tracking is
minimised with every drifted rig kept within the robust spec (or within what phase one
reached).  Each program is solved by an exchange method: the constraints of a few
frequencies first, then those the solution violates, until none is violated anywhere on
the grid (a few hundred active points instead of tens of thousands).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator.coefficients import DiscreteTF
from forcetune.compensator.conic import ConicProgram
from forcetune.compensator.filter_basis import FilterBasis
from forcetune.compensator.plant_set import PlantSet
from forcetune.compensator.prediction import Spec
from forcetune.errors import InputError

#: Convex programs per linearisation at most (exchange rounds).
EXCHANGE_ROUNDS = 16
#: Points added per rig and constraint family in one exchange round.
POINTS_PER_ROUND = 12
#: The second phase keeps the drifted rigs within this fraction of the robust spec where
#: the first phase reached it (a tenth of the spec in hand for the rigs between the
#: corners), else within what the first phase reached.
ROBUST_TARGET = 0.9
#: A quick answer (``stop_if_not_robust``) gives up after this many linearisations when
#: the drifted rigs still use more than ``HOPELESS`` times the robust spec.
HOPELESS_AFTER = 2
HOPELESS = 3.0
#: Frequencies the nominal rig's constraints start with (spread over the grid).
COARSE_POINTS = 20


@dataclass(frozen=True)
class Margins:
    """Least ``|1 + L|`` asked of each kind of rig (the modulus margin).

    Attributes
    ----------
    nominal : float
        The identified rig (0.3: the force moves by at most 3.3 times a relative error of
        the inner loop; a gain margin of at least 1.4 and a phase margin of at least 17
        degrees).
    stated : float
        Rigs inside the stated drift ranges.
    twice : float
        Rigs inside the stability ranges (stable, with a little room).
    band : float
        Inside the tracking band every rig may come this close to -1 (if its role asks for
        more elsewhere).  A design that tracks by cancelling the inner loop at a lightly
        damped resonance has ``|1 + L| = c_st w_n / k_lc`` there, by physics (0.028 on
        paper-case1); what bounds its sensitivity in the band is the robust spec on the
        drifted rigs, and 0.15 keeps it off the knife edge (a 15 % change of the loop).
    """

    nominal: float = 0.3
    stated: float = 0.25
    twice: float = 0.1
    band: float = 0.15

    def __post_init__(self) -> None:
        for name in ("nominal", "stated", "twice", "band"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v < 1):
                raise InputError(f"modulus margin {name} must be between 0 and 1, got {v!r}")

    def of(self, role: str) -> float:
        """The margin of a rig role outside the band."""
        return float(getattr(self, role))

    def required(self, role: str, in_band: np.ndarray) -> np.ndarray:
        """The margin a rig of ``role`` must keep at each frequency (``in_band`` a mask)."""
        m = self.of(role)
        return np.where(in_band, min(m, self.band), m)


@dataclass(frozen=True)
class Requirements:
    """What a robust design must meet.

    Attributes
    ----------
    spec : Spec
        Nominal tracking spec (default +-2 %, +-3 degrees).
    robust_spec : Spec
        Tracking spec on the drifted rigs (default +-5 %, +-5 degrees).
    margins : Margins
    max_command_gain : float
        Largest closed-loop ``|k_lc x_cmd / f_des|`` above the band (C2 = 1: about 1).
    max_noise_gain : float
        Largest closed-loop ``|x_cmd / n_x_st|`` and ``|k_lc x_cmd / n_f|`` above the band
        for noise on the ``x_st`` sensor and the load cell (C2 = 1: 1 and 0).
    """

    spec: Spec = field(default_factory=Spec)
    robust_spec: Spec = field(default_factory=lambda: Spec(0.05, 5.0))
    margins: Margins = field(default_factory=Margins)
    max_command_gain: float = 4.0
    max_noise_gain: float = 10.0

    def __post_init__(self) -> None:
        for name in ("max_command_gain", "max_noise_gain"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 1.0):
                raise InputError(f"{name.replace('_', ' ')} must be at least 1, got {v!r}")

    def weights(self, role: str) -> np.ndarray:
        """``1/tolerance`` of the real (magnitude) and imaginary (phase) error parts."""
        sp = self.spec if role == "nominal" else self.robust_spec
        return np.array([1.0 / sp.magnitude, 1.0 / math.radians(sp.phase_deg)])


@dataclass(frozen=True, eq=False)
class ControllerBases:
    """The filter families of a design.

    Attributes
    ----------
    g_r : FilterBasis
        ``f_des`` path, m/N.
    g_y : FilterBasis
        ``x_st`` path, m/m.
    g_f : FilterBasis or None
        Measured-force path, m/N (None: no force feedback).
    """

    g_r: FilterBasis
    g_y: FilterBasis
    g_f: FilterBasis | None = None

    @property
    def sizes(self) -> tuple[int, int, int]:
        """Parameters of ``G_r``, ``G_y`` and ``G_f``."""
        return self.g_r.size, self.g_y.size, 0 if self.g_f is None else self.g_f.size

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The parameters of each filter out of one vector."""
        nr, ny, nf = self.sizes
        return theta[:nr], theta[nr : nr + ny], theta[nr + ny : nr + ny + nf]

    def filters(self, theta: np.ndarray) -> tuple[DiscreteTF, DiscreteTF, DiscreteTF | None]:
        """``G_r``, ``G_y`` and ``G_f`` (None without force feedback) for ``theta``."""
        tr, ty, tf = self.split(theta)
        g_f = None if self.g_f is None else self.g_f.tf(tf)
        return self.g_r.tf(tr), self.g_y.tf(ty), g_f


@dataclass(frozen=True, eq=False)
class Synthesis:
    """A robust design and how it does on its rigs.

    Attributes
    ----------
    designed_delay_s : float
        ``tau_d``, s.
    bases : ControllerBases
    theta : ndarray
        The filters' parameters.
    nominal_fraction : float
        Worst ``max(|Re e| / tol_mag, |Im e| / tol_phase)`` of the nominal rig over the
        band, in units of the spec (at most 1: within it).
    robust_fraction : float
        The same over the stated-range rigs, in units of the robust spec.
    margins : ndarray, shape (P,)
        Least ``|1 + L|`` of each rig on the grid.
    loop : ndarray of complex, shape (P, F)
        ``1 + L`` of each rig (the linearisation point of a warm start).
    error : ndarray of complex, shape (P, F)
        ``e`` of each rig.
    iterations : int
        Linearisations solved.
    programs : int
        Convex programs solved (with the exchange rounds).
    history : list of (float, float)
        ``(nominal_fraction, robust_fraction)`` after each linearisation.
    status : str
        The last program's solver status.
    """

    designed_delay_s: float
    bases: ControllerBases
    theta: np.ndarray
    nominal_fraction: float
    robust_fraction: float
    margins: np.ndarray
    loop: np.ndarray
    error: np.ndarray
    iterations: int
    programs: int
    history: list[tuple[float, float]]
    status: str

    @property
    def force_feedback(self) -> bool:
        """The design feeds back the measured force."""
        return self.bases.g_f is not None

    def filters(self) -> tuple[DiscreteTF, DiscreteTF, DiscreteTF | None]:
        """``G_r``, ``G_y``, ``G_f``."""
        return self.bases.filters(self.theta)

    def score(self) -> tuple[bool, float, float]:
        """Ordering of designs: within the nominal spec first, then the robust fraction (at
        most 1 counts as met), then the nominal fraction."""
        return (
            self.nominal_fraction > 1.0,
            max(self.robust_fraction, 1.0),
            self.nominal_fraction,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "designed_delay_s": self.designed_delay_s,
            "force_feedback": self.force_feedback,
            "nominal_fraction": self.nominal_fraction,
            "robust_fraction": self.robust_fraction,
            "least_margin": float(np.min(self.margins)),
            "iterations": self.iterations,
            "programs": self.programs,
            "status": self.status,
        }


@dataclass(frozen=True, eq=False)
class _Maps:
    """Everything affine in the parameters ``x = (theta, gamma_nominal, gamma_robust)``."""

    loop: np.ndarray  # (P, F, n): 1 + L = 1 + loop @ x
    force: np.ndarray  # (P, B, n): H_f G_r exp(j w tau_d) at the band's points
    band: np.ndarray  # (B,) indices of the band in the grid
    limits: dict[str, tuple[np.ndarray, np.ndarray, float]]  # name: (indices, (K, n), limit)
    n: int
    weights: np.ndarray  # (P, 2)
    margins: np.ndarray  # (P, F): the least |1 + L| asked at each frequency
    nominal: int
    stated: np.ndarray


def _maps(plants: PlantSet, bases: ControllerBases, req: Requirements, tau_d: float) -> _Maps:
    g = plants.grid
    f = g.f_hz
    nr, ny, nf = bases.sizes
    n = nr + ny + nf + 2
    hx, hf = plants.x_st_per_x_cmd, plants.force_per_x_cmd
    loop = np.zeros((plants.size, f.size, n), dtype=complex)
    y = bases.g_y.matrix(f)
    loop[:, :, nr : nr + ny] = -hx[:, :, None] * y[None]
    if bases.g_f is not None:
        fm = bases.g_f.matrix(f)
        loop[:, :, nr + ny : nr + ny + nf] = -hf[:, :, None] * fm[None]
    band = np.flatnonzero(g.in_band)
    r = bases.g_r.matrix(f)
    force = np.zeros((plants.size, band.size, n), dtype=complex)
    shift = np.exp(2j * np.pi * f[band] * tau_d)
    force[:, :, :nr] = (hf[:, band] * shift[None])[:, :, None] * r[band][None]
    above = np.flatnonzero(g.above_band)
    k0 = float(plants.k_lc[0])
    limits: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}
    cmd = np.zeros((above.size, n), dtype=complex)
    cmd[:, :nr] = k0 * r[above]
    limits["command"] = (above, cmd, req.max_command_gain)
    noise = np.zeros((above.size, n), dtype=complex)
    noise[:, nr : nr + ny] = y[above]
    limits["x_st_noise"] = (above, noise, req.max_noise_gain)
    if bases.g_f is not None:
        fnoise = np.zeros((above.size, n), dtype=complex)
        fnoise[:, nr + ny : nr + ny + nf] = k0 * fm[above]
        limits["f_noise"] = (above, fnoise, req.max_noise_gain)
    return _Maps(
        loop=loop,
        force=force,
        band=band,
        limits=limits,
        n=n,
        weights=np.array([req.weights(r) for r in plants.roles]),
        margins=np.array([req.margins.required(r, g.in_band) for r in plants.roles]),
        nominal=0,
        stated=plants.indices("stated"),
    )


@dataclass(eq=False)
class _State:
    """A point, its loops and its scores."""

    x: np.ndarray
    loop: np.ndarray  # (P, F)
    error: np.ndarray  # (P, F) (zero outside the band)
    nominal: float
    robust: float
    margins: np.ndarray


def _times(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``a @ x`` over the last axis of a stack (as one 2-D product: numpy's stacked
    matrix-vector product is thirty times slower)."""
    return (a.reshape(-1, a.shape[-1]) @ x).reshape(a.shape[:-1])


def _evaluate(maps: _Maps, x: np.ndarray) -> _State:
    loop = 1.0 + _times(maps.loop, x)
    error = np.zeros_like(loop)
    b = maps.band
    error[:, b] = _times(maps.force, x) / loop[:, b] - 1.0
    w = maps.weights
    frac = np.maximum(np.abs(error.real) * w[:, :1], np.abs(error.imag) * w[:, 1:])
    nominal = float(np.max(frac[maps.nominal, b]))
    robust = float(np.max(frac[np.ix_(maps.stated, b)])) if maps.stated.size else 0.0
    return _State(x, loop, error, nominal, robust, np.min(np.abs(loop), axis=1))


def _linear_usage(maps: _Maps, x: np.ndarray, c: np.ndarray, bound: float | None) -> dict:
    """How much of each linearised constraint ``x`` uses at every point (1: on its bound)."""
    u = c / np.abs(c)
    loop = 1.0 + _times(maps.loop, x)
    rho = (loop * u.conj()).real
    out: dict[tuple[str, int], np.ndarray] = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        margin = np.where(rho > 0, maps.margins / rho, np.inf)
        b = maps.band
        num = _times(maps.force, x) - loop[:, b]
        rot = num * u[:, b].conj()
        w = maps.weights
        wn2 = np.maximum((rot.real * w[:, :1]) ** 2, (rot.imag * w[:, 1:]) ** 2)
        cb = c[:, b]
        phi = 2 * (loop[:, b] * cb.conj()).real - np.abs(cb) ** 2
        for p in range(maps.loop.shape[0]):
            out[("margin", p)] = margin[p]
            if p == maps.nominal or p in maps.stated:
                gamma = x[-2] if p == maps.nominal else (x[-1] if bound is None else bound)
                use = np.where(phi[p] > 0, wn2[p] / (max(gamma, 1e-12) * phi[p]), np.inf)
                out[("track", p)] = use
        for name, (idx, g, limit) in maps.limits.items():
            r0 = rho[maps.nominal, idx]
            out[(name, maps.nominal)] = np.where(r0 > 0, np.abs(g @ x) / (limit * r0), np.inf)
    return out


def _program(
    maps: _Maps, c: np.ndarray, x_c: np.ndarray, active: dict, phase: int, bound: float | None
) -> ConicProgram:
    """The convex program of one linearisation over the active points.

    Where the current point ``x_c`` (whose loop is ``c``) itself misses a bound (a point
    the last program's exchange had not reached), the bound there is relaxed to what
    ``x_c`` achieves, so that ``x_c`` is always feasible and the sequence cannot fail.
    """
    n = maps.n
    prog = ConicProgram(n)
    gammas = np.zeros((2, n))
    gammas[0, n - 2] = gammas[1, n - 1] = 1.0
    prog.nonnegative(gammas, np.zeros(2))
    u = c / np.abs(c)
    ac = np.abs(c)
    for (kind, p), idx in active.items():
        if idx.size == 0:
            continue
        if kind == "margin":
            gl = maps.loop[p, idx]
            m = np.minimum(maps.margins[p, idx], (1 - 1e-6) * ac[p, idx])
            prog.nonnegative((gl * u[p, idx].conj()[:, None]).real, u[p, idx].real - m)
        elif kind == "track":
            bi = maps.band[idx]
            gl = maps.loop[p, bi]
            cb = c[p, bi]
            ub = u[p, bi].conj()
            gn = (maps.force[p, idx] - gl) * ub[:, None]
            hn = -ub
            phi_g = 2 * (gl * cb.conj()[:, None]).real
            phi_h = 2 * cb.real - np.abs(cb) ** 2
            w = maps.weights[p]
            gamma_g = np.zeros((idx.size, n))
            gamma_h = np.zeros(idx.size)
            if p == maps.nominal:
                gamma_g[:, n - 2] = 1.0
            elif phase == 1:
                gamma_g[:, n - 1] = 1.0
            else:
                rot_c = (maps.force[p, idx] @ x_c - c[p, bi]) * ub
                w2 = maps.weights[p] ** 2
                used = np.maximum(rot_c.real**2 * w2[0], rot_c.imag**2 * w2[1]) / ac[p, bi] ** 2
                gamma_h[:] = np.maximum(bound, (1 + 1e-6) * used)
            for part_g, part_h, wj in ((gn.real, hn.real, w[0]), (gn.imag, hn.imag, w[1])):
                prog.second_order(
                    np.stack([gamma_g + phi_g, 2 * wj * part_g, gamma_g - phi_g]),
                    np.stack([gamma_h + phi_h, 2 * wj * part_h, gamma_h - phi_h]),
                )
        else:
            lim_idx, gmat, limit = maps.limits[kind]
            sel = lim_idx[idx]
            gl = maps.loop[maps.nominal, sel]
            uu = u[maps.nominal, sel].conj()
            rho_g = (gl * uu[:, None]).real
            gg = gmat[idx]
            lim = np.maximum(limit, (1 + 1e-6) * np.abs(gg @ x_c) / ac[maps.nominal, sel])
            z = np.zeros(idx.size)
            prog.second_order(
                np.stack([lim[:, None] * rho_g, gg.real, gg.imag]),
                np.stack([lim * uu.real, z, z]),
            )
    return prog


def _families(maps: _Maps) -> list[tuple[str, int, int]]:
    """``(kind, plant, number of points)`` of every constraint family."""
    fam = [("margin", p, maps.loop.shape[1]) for p in range(maps.loop.shape[0])]
    fam += [("track", p, maps.band.size) for p in [maps.nominal, *maps.stated.tolist()]]
    fam += [(name, maps.nominal, idx.size) for name, (idx, _, _) in maps.limits.items()]
    return fam


def _solve_linearisation(
    maps: _Maps, c: np.ndarray, x_c: np.ndarray, active: dict, phase: int, bound: float | None
) -> tuple[np.ndarray | None, str, int]:
    """One linearisation by the exchange method; ``active`` grows in place."""
    cost = np.zeros(maps.n)
    if phase == 1:
        cost[-1], cost[-2] = 1.0, 1e-3
    else:
        cost[-2] = 1.0
    x, status, programs = None, "not solved", 0
    for _ in range(EXCHANGE_ROUNDS):
        prog = _program(maps, c, x_c, active, phase, bound)
        sol = prog.solve(cost)
        import os

        if os.environ.get("FT_DEBUG"):
            print(
                f"    phase {phase} rows {prog.rows} n {maps.n} ipm {sol.iterations} {sol.status}"
            )
        programs += 1
        status = sol.status
        if not sol.usable:
            break
        x = sol.x
        usage = _linear_usage(maps, x, c, bound)
        added = 0
        for key, use in usage.items():
            new = _violated(use, active[key])
            if new.size:
                active[key] = np.union1d(active[key], new)
                added += new.size
        if not added:
            break
    return x, status, programs


def _carry(start: Synthesis, bases: ControllerBases) -> np.ndarray:
    """``start``'s parameters in ``bases`` (feedback filters; ``G_r`` only if the same size)."""
    if start.bases.sizes[1:] != bases.sizes[1:]:
        raise ValueError("a warm start needs the same feedback filter families")
    tr, ty, tf = start.bases.split(start.theta)
    if tr.size != bases.sizes[0]:
        tr = np.zeros(bases.sizes[0])
    return np.concatenate([tr, ty, tf])


def _violated(use: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Points to add: the peak of every run of violated points, then the worst others.

    Violations come in runs of neighbouring frequencies; the peak of each run is the most
    useful point to add (constraining it usually clears its run).
    """
    over = use > 1.0 + 1e-3
    over[active] = False
    if not over.any():
        return np.zeros(0, dtype=int)
    idx = np.flatnonzero(over)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    peaks = np.array([r[np.argmax(use[r])] for r in runs])
    if peaks.size > POINTS_PER_ROUND:
        peaks = peaks[np.argsort(-use[peaks])][:POINTS_PER_ROUND]
    return np.sort(peaks)


def synthesise(
    plants: PlantSet,
    bases: ControllerBases,
    requirements: Requirements,
    designed_delay_s: float,
    start: Synthesis | None = None,
    max_iterations: int = 12,
    tolerance: float = 0.05,
    good_enough: float = 0.1,
    stop_if_not_robust: bool = False,
) -> Synthesis:
    """The robust design for one designed delay.

    Parameters
    ----------
    plants : PlantSet
    bases : ControllerBases
    requirements : Requirements
    designed_delay_s : float
        ``tau_d``, s.
    start : Synthesis, optional
        A design on the same rigs with the same ``G_y`` and ``G_f`` families (e.g. for
        another designed delay) to start from: its feedback filters (and ``G_r`` where the
        family is the same); default the open loop (``G_y = G_f = 0``).
    max_iterations : int
        Linearisations at most.
    tolerance : float
        Stop a phase when a linearisation improves its objective by less than this
        fraction.
    good_enough : float
        Stop once the nominal rig uses at most this fraction of the spec (and the drifted
        rigs are within the robust spec).
    stop_if_not_robust : bool
        Return as soon as the first phase ends outside the robust spec, or after
        :data:`HOPELESS_AFTER` linearisations far outside it (a quick answer to "can this
        family be robust at all?").

    Returns
    -------
    Synthesis
    """
    maps = _maps(plants, bases, requirements, designed_delay_s)
    x = np.zeros(maps.n)
    if start is not None:
        x[:-2] = _carry(start, bases)
    state = _evaluate(maps, x)
    c = state.loop
    families = _families(maps)
    coarse = {
        size: np.unique(np.round(np.linspace(0, size - 1, COARSE_POINTS)).astype(int))
        for _, _, size in families
    }
    # The nominal rig starts with a coarse grid; the others with nothing: their constraints
    # are added where the solutions violate them (most of them never bind).
    active = {
        (kind, p): coarse[size].copy() if p == maps.nominal else np.zeros(0, dtype=int)
        for kind, p, size in families
    }
    phase, bound = 1, None
    history: list[tuple[float, float]] = []
    best: _State | None = None
    programs, status, iterations = 0, "not solved", 0
    for iterations in range(1, max_iterations + 1):
        x_c = x if best is None else best.x
        x_new, status, used = _solve_linearisation(maps, c, x_c, active, phase, bound)
        programs += used
        if x_new is None:
            break
        new = _evaluate(maps, x_new)
        if best is not None and _worse(new, best, phase, bound):
            new = _backtrack(maps, best, x_new, phase, bound)
            if new is None:
                break
        history.append((new.nominal, new.robust))
        improved = best is None or _gain(new, best, phase) > tolerance
        best, c = new, new.loop
        if best.robust <= ROBUST_TARGET and best.nominal <= good_enough:
            break
        if stop_if_not_robust and iterations >= HOPELESS_AFTER and best.robust > HOPELESS:
            break
        if phase == 1 and (best.robust <= ROBUST_TARGET or not improved):
            if stop_if_not_robust and best.robust > 1.0:
                break
            phase, bound = 2, max(ROBUST_TARGET, best.robust * (1 + 1e-3)) ** 2
        elif phase == 2 and not improved:
            break
    if best is None:
        best = state
    return Synthesis(
        designed_delay_s=float(designed_delay_s),
        bases=bases,
        theta=best.x[:-2].copy(),
        nominal_fraction=best.nominal,
        robust_fraction=best.robust,
        margins=best.margins,
        loop=best.loop,
        error=best.error,
        iterations=iterations,
        programs=programs,
        history=history,
        status=status,
    )


#: Step fractions tried towards a program's solution that made things worse.
BACKTRACK = (0.5, 0.25, 0.125)


def _backtrack(
    maps: _Maps, old: _State, x_new: np.ndarray, phase: int, bound: float | None
) -> _State | None:
    """A shorter step towards ``x_new`` that is not worse than ``old``, or None.

    The tracking constraints weigh the magnitude and phase errors differently, which the
    linearisation represents exactly only at its own point; a long step can overshoot.
    Every point between the old one and the solution satisfies the linearised constraints
    (they are convex), so the stability argument holds for it too.
    """
    for a in BACKTRACK:
        s = _evaluate(maps, old.x + a * (x_new - old.x))
        if not _worse(s, old, phase, bound):
            return s
    return None


def _gain(new: _State, old: _State, phase: int) -> float:
    """Relative improvement of the phase's objective."""
    a, b = (old.robust, new.robust) if phase == 1 else (old.nominal, new.nominal)
    return (a - b) / max(a, 1e-12)


def _worse(new: _State, old: _State, phase: int, bound: float | None) -> bool:
    """A step that made the phase's objective (or the robust bound) clearly worse."""
    if phase == 1:
        return new.robust > old.robust * (1 + 1e-2)
    limit = math.sqrt(bound) if bound is not None else math.inf
    return new.nominal > old.nominal * (1 + 1e-2) or new.robust > limit * (1 + 1e-2)
