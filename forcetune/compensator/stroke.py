"""The stroke and velocity a force test needs with a compensator, against the rig's limits.

With ``f = r f_des`` (``r`` the predicted force ratio), the piston must move
``x_p = (1/k_lc + S) f`` and the command is ``x_cmd = x_p / IL``: an inner loop that
droops asks for more command than piston travel, and an equaliser that makes up for it
asks for exactly that.  Both are checked for a force excitation (line by line, peaks of
the oversampled reconstruction with the fades) or for the worst steady sine of a peak
force.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcetune.compensator.coefficients import Coefficients
from forcetune.compensator.prediction import force_ratio, stroke_ratio
from forcetune.errors import InputError
from forcetune.excitation import Multisine, response_extremes
from forcetune.rig.limits import LimitExceeded, LimitRefusal, largest_scale
from forcetune.sysid.model import IdentifiedModel, InnerLoopModel


@dataclass(frozen=True)
class StrokeCheck:
    """The stroke (and piston velocity) a force test will need against the rig's limits.

    Attributes
    ----------
    source : str
        What was checked (an excitation id, or a peak force).
    x_p_peak_m, x_cmd_peak_m : float
        Largest piston displacement and position command, m (from mid-stroke).
    required_m : float
        The larger of the two, m.
    limit_m : float or None
        The rig's stroke limit (displacement from mid-stroke), m.
    worst_hz : float or None
        For a peak force: the line where a sine of that peak needs the most stroke.
    velocity_peak_m_per_s : float or None
        Largest piston velocity, m/s.
    velocity_limit_m_per_s : float or None
        The rig's velocity limit, m/s.
    peak_force_n : float or None
        Peak of the force checked (the excitation's reconstruction, or the sine's
        amplitude), N: every figure above is linear in it.
    velocity_worst_hz : float or None
        For a peak force: the line where a sine of that peak needs the most velocity.
    """

    source: str
    x_p_peak_m: float
    x_cmd_peak_m: float
    required_m: float
    limit_m: float | None
    worst_hz: float | None = None
    velocity_peak_m_per_s: float | None = None
    velocity_limit_m_per_s: float | None = None
    peak_force_n: float | None = None
    velocity_worst_hz: float | None = None

    def uses(self) -> dict[str, tuple[float, float, str]]:
        """The limits given: ``quantity -> (value, limit, what)`` (SI units)."""
        out = {}
        if self.limit_m is not None:
            out["stroke"] = (self.required_m, self.limit_m, "of stroke")
        if self.velocity_limit_m_per_s is not None and self.velocity_peak_m_per_s is not None:
            out["velocity"] = (
                self.velocity_peak_m_per_s, self.velocity_limit_m_per_s, "of piston velocity"
            )  # fmt: skip
        return out

    @property
    def exceeded(self) -> list[str]:
        """The limits exceeded (``stroke``, ``velocity``), in that order."""
        return [q for q, (v, lim, _) in self.uses().items() if v > lim]

    @property
    def heading(self) -> str:
        """What the refusal is, by the limits exceeded: ``over-stroke``, ``over-velocity``
        or both."""
        names = {"stroke": "over-stroke", "velocity": "over-velocity"}
        return " and ".join(names[q] for q in self.exceeded) or "within the limits"

    @property
    def largest_scale(self) -> float | None:
        """Largest factor the force could be scaled by with every limit given met
        (None without a limit)."""
        uses = self.uses()
        return largest_scale((v, lim) for v, lim, _ in uses.values()) if uses else None

    @property
    def largest_peak_force_n(self) -> float | None:
        """Largest peak of the same force signal that meets every limit given, N."""
        k = self.largest_scale
        return None if k is None or self.peak_force_n is None else k * self.peak_force_n

    @property
    def limiting(self) -> str | None:
        """What is exceeded, for the attainability (``stroke``, ``velocity``, ``stroke
        and velocity``), None when nothing is."""
        return " and ".join(self.exceeded) or None

    @property
    def stroke_ok(self) -> bool | None:
        """Within the stroke limit (None when no limit was given)."""
        return None if self.limit_m is None else self.required_m <= self.limit_m

    @property
    def velocity_ok(self) -> bool | None:
        """Within the velocity limit (None when there is no limit or no figure)."""
        if self.velocity_limit_m_per_s is None or self.velocity_peak_m_per_s is None:
            return None
        return self.velocity_peak_m_per_s <= self.velocity_limit_m_per_s

    @property
    def ok(self) -> bool | None:
        """Within every limit given (None when no limit was given)."""
        checks = [c for c in (self.stroke_ok, self.velocity_ok) if c is not None]
        return None if not checks else all(checks)

    @staticmethod
    def _figure(quantity: str, value: float) -> str:
        return f"{1e3 * value:.4g} mm" if quantity == "stroke" else f"{value:.3g} m/s"

    def _line(self, quantity: str) -> str:
        """Where a sine needs the most of a quantity (empty for an excitation)."""
        hz = self.worst_hz if quantity == "stroke" else self.velocity_worst_hz
        if hz is None:
            return ""
        what = "stroke" if quantity == "stroke" else "piston velocity"
        return f"at {hz:.4g} Hz, the line of the band that needs the most {what}"

    def refusal(self) -> LimitRefusal | None:
        """The limit refusal (:class:`~forcetune.rig.limits.LimitRefusal`) of a force
        test over a limit given, None within them: the limits exceeded and only those,
        and the largest factor of the force (with its peak) that meets every limit."""
        uses = self.uses()
        over = self.exceeded
        if not over or self.largest_scale is None:
            return None
        units = {"stroke": "m", "velocity": "m/s"}
        hz = {"stroke": self.worst_hz, "velocity": self.velocity_worst_hz}
        return LimitRefusal(
            tuple(
                LimitExceeded(q, uses[q][0], uses[q][1], units[q],
                              {"source": self.source}
                              | ({} if hz[q] is None else {"frequency_hz": hz[q]}))
                for q in sorted(over, key=lambda q: uses[q][1] / uses[q][0])
            ),
            self.largest_scale, "the force", self.peak_force_n, "N", "peak force",
        )

    def describe(self) -> str:
        """One line for messages.

        Over a limit, it names the limits exceeded and only those (value, limit, margin;
        for a sine, the line that needs the most) and the largest factor of the force that
        meets every limit given, with its peak (:meth:`refusal`); otherwise what is
        needed of each limit and its margin.
        """
        uses = self.uses()
        refusal = self.refusal()
        if refusal is not None:
            parts = []
            for e in refusal.exceeded:
                line = self._line(e.quantity)
                parts.append(
                    f"{self._figure(e.quantity, e.value)} {uses[e.quantity][2]} against a limit"
                    f" of {self._figure(e.quantity, e.limit)} (margin {100 * e.margin:+.1f} %"
                    + (f"; {line})" if line else ")")
                )
            return f"{self.source} needs " + " and ".join(parts) + f"; {refusal.remedy()}"
        line = self._line("stroke")
        s = f"{self.source}" + (f" ({line})" if line else "")
        s += f" needs {1e3 * self.required_m:.4g} mm of stroke"
        if "stroke" in uses:
            s += f" (limit {1e3 * self.limit_m:.4g} mm, margin {100 * (1 - self.required_m / self.limit_m):+.1f} %)"
        if self.velocity_peak_m_per_s is not None:
            s += f" and {self.velocity_peak_m_per_s:.3g} m/s of piston velocity"
            if "velocity" in uses:
                v, lim, _ = uses["velocity"]
                s += f" (limit {lim:.3g} m/s, margin {100 * (1 - v / lim):+.1f} %)"
        return s

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        d = dataclasses.asdict(self)
        d["ok"] = self.ok
        d["stroke_ok"] = self.stroke_ok
        d["velocity_ok"] = self.velocity_ok
        d["exceeded"] = self.exceeded
        d["largest_scale"] = self.largest_scale
        d["largest_peak_force_n"] = self.largest_peak_force_n
        return d


def command_ratios(
    design: Coefficients, model: IdentifiedModel, f_hz: np.ndarray, il: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``x_p / f_des`` and ``x_cmd / f_des`` predicted at ``f_hz`` (m/N)."""
    k = model.compliance.k_lc
    sc = model.structure.compliance(f_hz)
    g_r, g_y, g_f = design.response(f_hz)
    ratio = force_ratio(g_r, g_y, sc, k, il, g_f)
    x_p = stroke_ratio(sc, k, ratio)
    return x_p, x_p / il


def stroke_check(
    design: Coefficients,
    model: IdentifiedModel,
    f_hz: np.ndarray,
    inner_loop_measured: np.ndarray,
    *,
    excitation: Multisine | None = None,
    peak_force: float | None = None,
    limit_m: float | None = None,
    velocity_limit: float | None = None,
    inner_loop_model: InnerLoopModel | None = None,
) -> StrokeCheck | None:
    """The stroke and velocity a force test needs with this compensator.

    For an ``excitation`` (a force multisine) the steady-state piston displacement and
    command are built line by line from the predicted ``x_p / f_des`` and
    ``x_cmd / f_des`` (the inner loop from ``inner_loop_model``, default the identified
    model's best, at the excitation's lines) and their peaks taken on the 16x oversampled
    reconstruction with the fades (:func:`~forcetune.excitation.response_extremes`).  For
    a ``peak_force`` it is the stroke of a steady sine of that amplitude at the measured
    line that needs the most (on a lightly damped structure, the resonance): a broadband
    force of the same peak spreads its power over the band and needs much less, which
    ``excitation`` checks exactly.  The velocity is the piston's (``x_p`` differentiated).

    Returns None when neither is given.
    """
    if excitation is not None:
        if excitation.kind != "force":
            raise InputError(
                f"excitation {excitation.id} drives {excitation.signal_name}; the stroke check"
                " needs a force excitation (kind force, f_des)"
            )
        fe = excitation.frequencies_hz
        il_model = inner_loop_model or model.inner_loop_dynamic or model.inner_loop
        il = il_model.response(fe)
        x_p, x_cmd = command_ratios(design, model, fe, il)
        xp_ext = response_extremes(excitation, x_p)
        peaks = [xp_ext["value"], response_extremes(excitation, x_cmd)["value"]]
        peak = excitation.peak_intersample
        source = f"force excitation {excitation.id} (peak {peak:.4g} N)"
        return StrokeCheck(
            source, peaks[0], peaks[1], max(peaks), limit_m, None, xp_ext["rate"],
            velocity_limit, peak,
        )  # fmt: skip
    if peak_force is not None:
        if not (math.isfinite(peak_force) and peak_force > 0):
            raise InputError(f"peak force must be positive, got {peak_force!r} N")
        x_p, x_cmd = command_ratios(design, model, f_hz, inner_loop_measured)
        worst = np.maximum(np.abs(x_p), np.abs(x_cmd))
        i = int(np.argmax(worst))
        speeds = 2 * np.pi * f_hz * np.abs(x_p)
        j = int(np.argmax(speeds))
        velocity = float(peak_force * speeds[j])
        return StrokeCheck(
            f"a {peak_force:g} N sine",
            float(peak_force * np.abs(x_p[i])),
            float(peak_force * np.abs(x_cmd[i])),
            float(peak_force * worst[i]),
            limit_m,
            float(f_hz[i]),
            velocity,
            velocity_limit,
            float(peak_force),
            float(f_hz[j]),
        )
    return None
