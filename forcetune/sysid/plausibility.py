"""Physical plausibility of an identification: wrong channel maps named, not fitted.

A channel map that reads a channel in the wrong unit (mm as m, kN as N), swaps two
channels or flips a sign gives spectra that no servo-hydraulic rig produces; fitted as
they are, they give a model that looks fine and a compensator that is wrong.  Three facts
hold for every rig forcetune identifies (``physics.md`` section 2) and are checked on the
spectra before any fit (:func:`check_spectra`):

* the inner loop is a position loop: the actuator integrates the valve flow, so
  ``x_p/x_cmd`` tends to 1 at low frequency (the leak flow leaves an error of 0.1 % on
  the paper rig);
* the added compliance is a spring, ``f = k_lc (x_p - x_st)`` with ``k_lc > 0``;
* the structure, seen from its force, is a mass-spring-damper,
  ``f/x_st = k_st + c_st s + m_st s^2`` with ``m_st, k_st > 0``.

When the spectra as mapped break one of them, the same checks are made with each map
fault a user commonly makes undone (a sign flipped on one channel, ``x_p`` and ``x_st``
swapped); the one that makes the rig physical is named, with the map line to look at.

A unit error on ``f`` scales ``m_st``, ``k_st`` and ``k_lc`` by one factor and leaves every
ratio (``f_n``, ``zeta``, ``k_lc/k_st``, the inner loop) unchanged: no check on the
spectra alone can see it.  With a rig file (``identify --rig``, or the one a forcetune log
carries) the identified values are compared with the rig's (:func:`check_against_rig`).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from forcetune.errors import InputError
from forcetune.sysid.compliance import linear_stiffness
from forcetune.sysid.frf import PeriodicSpectra
from forcetune.sysid.model import ComplianceModel, StructureModel
from forcetune.sysid.relation import relation_data
from forcetune.sysid.structure import linear_start

#: Lowest excited lines whose least-squares ratio gives the inner loop's low-frequency gain.
LOW_LINES = 3

#: ``|x_p/x_cmd|`` at the lowest lines outside [1/GAIN_WARN, GAIN_WARN] is a warning.  A
#: tuned position loop's resonant peak stays below +6 dB (a factor 2; beyond it the loop
#: has less than ~30 deg of phase margin), and a multisine meant to identify the loop starts
#: well below its bandwidth, where the gain has not fallen to 1/2 (-6 dB).
GAIN_WARN = 2.0

#: Beyond a factor 10 (+-20 dB) no position loop is measured (a +20 dB peak is a loop with a
#: gain margin of 1.1, a -20 dB gain a line a decade above its bandwidth); unit mistakes
#: come in factors of 25.4 or more (in/mm, mm/m, kN/N): refused.
GAIN_REFUSE = 10.0

#: Phase of ``x_p/x_cmd`` at the lowest lines beyond which it is a sign flip, deg.  Its lag
#: there is the delay's (0.2 deg at 0.5 Hz for 1 ms) plus less than 90 deg of the loop's
#: own dynamics below its bandwidth; 135 deg is halfway to the 180 deg of a flipped sign.
SIGN_PHASE_DEG = 135.0

#: Identified ``m_st``, ``k_st``, ``k_lc`` and ``f_n`` within a factor RIG_WARN of the rig
#: file's agree with it.  A rig file's values are nominal (design drawings, a
#: spring's catalogue rate, a specimen's estimated mass) and 10-30 % off is common; a factor
#: 2 is beyond that and below the smallest unit mistake (4.45 for lbf vs N).
RIG_WARN = 2.0

#: Beyond a factor 10 the identified rig is not the rig of the file, or a channel is read in
#: the wrong unit: refused.
RIG_REFUSE = 10.0

#: Unit mix-ups a factor may come from, by quantity: ``factor: (read too large, too small)``.
UNIT_FACTORS = {
    "length": {
        10.0: ("a factor 10", "a factor 10"),
        100.0: ("cm read as m", "m read as cm"),
        1000.0: ("mm read as m", "m read as mm"),
        1e6: ("um read as m", "m read as um"),
        25.4: ("mm read as in", "in read as mm"),
        1 / 0.0254: ("m read as in", "in read as m"),
    },
    "force": {
        10.0: ("a factor 10", "a factor 10"),
        1000.0: ("N read as kN", "kN read as N"),
        1e6: ("N read as MN", "MN read as N"),
        4.44822: ("N read as lbf", "lbf read as N"),
        4448.22: ("N read as kip", "kip read as N"),
    },
}


@dataclass(frozen=True)
class Finding:
    """One failed check.

    Attributes
    ----------
    message : str
        What is wrong, the likely map error and the line to look at.
    refuse : bool
        Gross: no model is made.
    """

    message: str
    refuse: bool = False


@dataclass(frozen=True)
class RigFacts:
    """What the checks look at in one set of spectra.

    Attributes
    ----------
    inner_gain : complex
        Least-squares ``x_p/x_cmd`` over the :data:`LOW_LINES` lowest lines.
    k_lc : float
        Least-squares ``f/(x_p - x_st)`` over every line, N/m.
    m_st, k_st : float
        Linear least-squares fit of ``f = (k + c s + m s^2) x_st`` (with transient), kg, N/m.
    """

    inner_gain: complex
    k_lc: float
    m_st: float
    k_st: float

    def to_dict(self) -> dict[str, float]:
        return {
            "inner_gain_low": abs(self.inner_gain),
            "inner_phase_low_deg": math.degrees(cmath.phase(self.inner_gain)),
            "k_lc_linear": self.k_lc,
            "m_st_linear": self.m_st,
            "k_st_linear": self.k_st,
        }

    def gross(self) -> list[str]:
        """The physical facts these spectra break grossly, as text (empty: none)."""
        out = []
        g = abs(self.inner_gain)
        if not (1 / GAIN_REFUSE <= g <= GAIN_REFUSE):
            out.append(f"|x_p/x_cmd| = {g:.4g} at the lowest lines (a position loop gives 1)")
        if abs(math.degrees(cmath.phase(self.inner_gain))) > SIGN_PHASE_DEG:
            out.append(f"x_p/x_cmd = {_complex(self.inner_gain)} at the lowest lines (not +1)")
        if not self.k_lc > 0:
            out.append(f"f/(x_p - x_st) = {self.k_lc:.4g} N/m (a spring's is positive)")
        if not (math.isnan(self.m_st) or (self.m_st > 0 and self.k_st > 0)):
            out.append(
                f"f/x_st gives m_st = {self.m_st:.4g} kg, k_st = {self.k_st:.4g} N/m"
                " (a mass-spring-damper's are positive)"
            )
        return out


def _complex(z: complex) -> str:
    return f"{abs(z):.3g} at {math.degrees(cmath.phase(z)):.0f} deg"


def rig_facts(spectra: Sequence[PeriodicSpectra]) -> RigFacts:
    """The :class:`RigFacts` of one or more logs' spectra (fitted together)."""
    num = den = 0.0
    for ps in spectra:
        u, y = ps.mean("x_cmd")[:LOW_LINES], ps.mean("x_p")[:LOW_LINES]
        num = num + complex(np.sum(np.conj(u) * y))
        den += float(np.sum(np.abs(u) ** 2))
    gain = num / den if den > 0 else complex("nan")
    k_lc = linear_stiffness([relation_data(ps, "x_p-x_st", "f") for ps in spectra])
    struct = [relation_data(ps, "x_st", "f") for ps in spectra]
    m = k = float("nan")
    # As many lines as fit_structure needs (3 parameters and a degree-3 transient per
    # log); with fewer it refuses with its own message, and the start would mean nothing.
    if 2 * sum(d.s.size for d in struct) >= 3 + 4 * len(struct) + 2:
        m, _, k = linear_start(struct)
    return RigFacts(complex(gain), float(k_lc), float(m), float(k))


def _negated(name: str) -> Callable[[dict], dict]:
    return lambda sp: {**sp, name: -sp[name]}


def _swapped(a: str, b: str) -> Callable[[dict], dict]:
    return lambda sp: {**sp, a: sp[b], b: sp[a]}


#: Map faults checked, in order: (what, signals whose map lines to show, undo).
FAULTS: tuple[tuple[str, tuple[str, ...], Callable[[dict], dict]], ...] = (
    (
        "the sign of f is flipped (a negative scale, or the load cell's polarity)",
        ("f",),
        _negated("f"),
    ),
    ("x_p and x_st are swapped", ("x_p", "x_st"), _swapped("x_p", "x_st")),
    ("the sign of x_st is flipped", ("x_st",), _negated("x_st")),
    ("the sign of x_p is flipped", ("x_p",), _negated("x_p")),
    ("the sign of x_cmd is flipped", ("x_cmd",), _negated("x_cmd")),
)


def unit_factor(ratio: float, quantity: str) -> str:
    """``ratio`` (a ``quantity`` read that much too large) and the unit mix-up of
    :data:`UNIT_FACTORS` it is nearest to (within 10 %), as text."""
    r = abs(ratio)
    big = r if r >= 1 else 1 / r
    for factor, (large, small) in UNIT_FACTORS[quantity].items():
        if abs(math.log(big / factor)) < math.log(1.1):
            return f"{r:.4g} ({large if r >= 1 else small}?)"
    return f"{r:.4g}"


def check_spectra(
    spectra: Sequence[PeriodicSpectra],
    origin: Callable[[str], str],
    command_scale: float | None = None,
) -> tuple[list[Finding], dict[str, Any]]:
    """Check the logs' spectra against the facts every rig obeys (module docstring).

    Parameters
    ----------
    spectra : sequence of PeriodicSpectra
        Each log's spectra, with ``x_cmd``, ``x_p``, ``x_st`` and ``f``.
    origin : callable
        ``origin(signal)``: where the signal comes from (the map line), for messages.
    command_scale : float, optional
        Recorded ``x_cmd`` over the excitation's amplitude, when ``x_cmd`` is the
        excitation (position mode): tells a wrong ``x_cmd`` scale from a wrong ``x_p``.

    Returns
    -------
    findings : list of Finding
        Failed checks (a refusal first).
    figures : dict
        :meth:`RigFacts.to_dict` of the spectra as mapped.
    """
    facts = rig_facts(spectra)
    figures = facts.to_dict()
    findings: list[Finding] = []
    broken = facts.gross()
    gain_off = [b for b in broken if b.startswith("|x_p/x_cmd|")]
    if broken and not gain_off:
        for what, names, undo in FAULTS:
            fixed = [replace(ps, spectra=undo(ps.spectra)) for ps in spectra]
            if not rig_facts(fixed).gross():
                lines = "; ".join(origin(n) for n in names)
                findings.append(
                    Finding(
                        f"the logged rig is not physical ({'; '.join(broken)}) and would be"
                        f" if {what}: check the channel map ({lines})",
                        refuse=True,
                    )
                )
                return findings, figures
        findings.append(
            Finding(
                f"the logged rig is not physical ({'; '.join(broken)}): check the channel"
                " map's fields, scales and signs ("
                + "; ".join(origin(n) for n in ("x_cmd", "x_p", "x_st", "f"))
                + ")",
                refuse=True,
            )
        )
        return findings, figures
    g = abs(facts.inner_gain)
    if gain_off or not (1 / GAIN_WARN <= g <= GAIN_WARN):
        findings.append(Finding(_gain_message(g, origin, command_scale), refuse=bool(gain_off)))
    return findings, figures


def _gain_message(g: float, origin: Callable[[str], str], command_scale: float | None) -> str:
    """Which scale a low-frequency gain ``g`` of ``x_p/x_cmd`` points at."""
    head = (
        f"the inner loop's gain x_p/x_cmd at the lowest excited lines is {g:.4g};"
        " a position loop's is 1"
    )
    if command_scale is not None and abs(math.log(command_scale * g)) < math.log(GAIN_WARN):
        # x_cmd is off from the excitation by as much as x_p is off from x_cmd: x_cmd's
        # scale is wrong (the excitation was played at its level and x_p followed it).
        return (
            f"{head}, and x_cmd is {unit_factor(command_scale, 'length')} x the excitation's"
            " amplitude:"
            f" x_cmd is read in the wrong unit; check its scale ({origin('x_cmd')})"
        )
    if command_scale is not None and abs(math.log(command_scale)) < math.log(1.1):
        return (
            f"{head}, and x_cmd matches the excitation's amplitude: x_p is read"
            f" {unit_factor(g, 'length')} x too large; check its scale"
            f" ({origin('x_p')})"
        )
    return (
        f"{head}: x_cmd or x_p is read in the wrong unit; check their scales"
        f" ({origin('x_cmd')}; {origin('x_p')})"
    )


#: Damping ratio above which the "structure" has no resonance: a structure tested for its
#: dynamics is underdamped (zeta 0.01-0.2 for steel, concrete and isolated specimens);
#: zeta > 1 is a dashpot, or an x_st channel that is not the structure's displacement.
ZETA_MAX = 1.0


def check_structure(structure: StructureModel, origin: Callable[[str], str]) -> list[Finding]:
    """Warn when the fitted structure's damping is not physical (``zeta`` negative beyond
    3 standard deviations, or above :data:`ZETA_MAX`)."""
    zeta, sd = structure.zeta, structure.std["zeta"]
    if zeta < -3 * sd:
        return [
            Finding(
                f"the structure's damping is negative (zeta = {zeta:.3g} +- {sd:.2g}): an"
                " active structure, or x_st and f not measured at the same point; check"
                f" their channels ({origin('x_st')}; {origin('f')})"
            )
        ]
    if zeta > ZETA_MAX:
        return [
            Finding(
                f"the structure is overdamped (zeta = {zeta:.3g}): no resonance in x_st/f;"
                f" check that x_st is the structure's displacement ({origin('x_st')})"
            )
        ]
    return []


def check_against_rig(
    structure: StructureModel,
    compliance: ComplianceModel,
    rig: Any,
    origin: Callable[[str], str],
    rig_source: str = "the rig file",
) -> tuple[list[Finding], dict[str, Any]]:
    """Compare the identified structure and ``k_lc`` with a rig file's.

    Parameters
    ----------
    structure : StructureModel
    compliance : ComplianceModel
    rig : forcetune.rig.Rig
    origin : callable
        ``origin(signal)``: where the signal comes from, for messages.
    rig_source : str
        The rig file's name, for messages.

    Returns
    -------
    findings : list of Finding
        Warnings beyond :data:`RIG_WARN`, a refusal beyond :data:`RIG_REFUSE`.
    figures : dict
        Identified over rig value for ``m_st``, ``k_st``, ``k_lc``, ``f_n_hz``.
    """
    ident = {
        "m_st": structure.m_st,
        "k_st": structure.k_st,
        "k_lc": compliance.k_lc,
        "f_n_hz": structure.f_n_hz,
    }
    ref = {
        "m_st": rig.structure.m_st,
        "k_st": rig.structure.k_st,
        "k_lc": rig.compliance.k_lc,
        "f_n_hz": rig.structure.f_n_hz,
    }
    ratio = {k: ident[k] / ref[k] for k in ident}
    figures = {"rig": rig_source, "ratio": ratio, "warn_factor": RIG_WARN}
    off = {k: r for k, r in ratio.items() if abs(math.log(r)) > math.log(RIG_WARN)}
    if not off:
        return [], figures
    gross = any(abs(math.log(r)) > math.log(RIG_REFUSE) for r in off.values())
    listed = ", ".join(f"{k} {ident[k]:.4g} vs {ref[k]:.4g} ({ratio[k]:.3g}x)" for k in off)
    head = f"the identified rig disagrees with {rig_source} by more than {RIG_WARN:g}x: {listed}"
    forces = [ratio[k] for k in ("m_st", "k_st", "k_lc")]
    common = math.exp(float(np.mean(np.log(forces))))
    same = all(abs(math.log(r / common)) < math.log(1.25) for r in forces)
    if same and "f_n_hz" not in off:
        # m_st, k_st and k_lc all scaled alike and f_n right: the force channel's scale.
        msg = (
            f"{head}; m_st, k_st and k_lc are all {unit_factor(common, 'force')} x the rig's and f_n"
            f" agrees: f is read in the wrong unit; check its scale ({origin('f')})"
        )
    elif "k_lc" in off and not {"m_st", "k_st"} & set(off):
        msg = (
            f"{head}: the compliance spring differs; check the rig file's [compliance], and"
            f" the scales of x_p and x_st ({origin('x_p')}; {origin('x_st')})"
        )
    else:
        msg = (
            f"{head}: another specimen than the rig file's, or a channel in the wrong unit;"
            f" check the scales of f and x_st ({origin('f')}; {origin('x_st')})"
        )
    return [Finding(msg, refuse=gross)], figures


def settle(findings: Sequence[Finding]) -> list[str]:
    """Raise the first refusal; return the warnings' messages.

    Raises
    ------
    InputError
        With the first refusal's message.
    """
    for f in findings:
        if f.refuse:
            raise InputError(f.message)
    return [f.message for f in findings]
