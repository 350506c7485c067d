"""A campaign's settings: ``campaign.toml`` (``format = "forcetune.campaign/1"``).

Written with the defaults by the first ``forcetune campaign add`` and edited by the user;
every key is optional::

    format = "forcetune.campaign/1"
    name = "specimen A, effective force tests"

    [identify]                 # how each identification run is identified
    band_hz = [0.5, 20.0]      # default: every excited line
    dynamic = true             # also fit the delay-rational inner-loop model
    rig = "lab.toml"           # rig file (or bundled name) of the map sanity checks
                               # (default: the rig a forcetune log carries)

    [drift]                    # when a change between runs is flagged
    coverage = 2.0             # ... it must exceed its threshold by this many standard deviations
    f_n = 0.015                # fractions of the reference value
    zeta = 0.5
    m_st = 0.03
    k_st = 0.03
    k_lc = 0.03
    tau_s = "robustness"       # the inner-loop delay: the compensator's robustness range, or s
    tracking = true            # flag the compensator predicted out of its spec on a later model

    [force]                    # how force runs are judged
    spec_magnitude = 0.02      # default: the spec the compensator was designed for
    spec_phase_deg = 3.0
    j2_aligned_max = 0.05      # verdict of a force history (no multisine): J2 after J1

The structural thresholds are the sizes ``physics.md`` states its sensitivities for
(3 % in ``m_st``, ``k_st``, ``k_lc``; ``f_n = sqrt(k/m)/2 pi`` moves half as much as ``k``;
"+50 % in zeta gives +-2.5 %": damping matters little).  The inner-loop delay's default is
not a number: it is the range of identified delays that the rig variation the
compensator was designed for produces (:mod:`forcetune.campaign.drift`).  Validation is
strict: an unknown key or a bad value is one line naming the file and the key.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcetune.compensator.prediction import Spec
from forcetune.errors import InputError
from forcetune.fileio import regular_file

FORMAT = "forcetune.campaign/1"
FILE = "campaign.toml"

#: The parameters whose drift is followed, in display order: name -> (what, unit).
PARAMETERS = {
    "f_n": ("structure's natural frequency", "Hz"),
    "zeta": ("structure's damping ratio", ""),
    "k_st": ("structure's stiffness", "N/m"),
    "m_st": ("structure's mass", "kg"),
    "k_lc": ("added-compliance stiffness", "N/m"),
    "tau_s": ("phase-slope fit delay", "s"),
}

#: Default thresholds, fractions of the reference (``tau_s``: see :class:`DriftRules`).
DEFAULT_THRESHOLDS: dict[str, float] = {
    "f_n": 0.015,
    "zeta": 0.5,
    "m_st": 0.03,
    "k_st": 0.03,
    "k_lc": 0.03,
}
ROBUSTNESS = "robustness"


@dataclass(frozen=True)
class IdentifyOptions:
    """How identification runs are identified (:func:`forcetune.pipeline.identify.identify`).

    Attributes
    ----------
    band_hz : (float, float), optional
    dynamic : bool
    rig : str, optional
        Rig file or bundled name for the map sanity checks (a relative path is relative
        to the campaign directory).
    """

    band_hz: tuple[float, float] | None = None
    dynamic: bool = True
    rig: str | None = None


@dataclass(frozen=True)
class DriftRules:
    """When a change between runs is flagged.

    Attributes
    ----------
    thresholds : dict of str to float
        Relative thresholds of ``f_n``, ``zeta``, ``m_st``, ``k_st``, ``k_lc``.
    tau_s : float or None
        Threshold of the inner-loop delay, s; None: the compensator's robustness range.
    coverage : float
        How many standard deviations of the change it must exceed the threshold by.
    tracking : bool
        Flag the compensator predicted out of its spec on a later identified model.
    """

    thresholds: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_THRESHOLDS))
    tau_s: float | None = None
    coverage: float = 2.0
    tracking: bool = True


@dataclass(frozen=True)
class ForceOptions:
    """How force runs are judged.

    Attributes
    ----------
    spec : Spec, optional
        Tracking spec of force multisines (default: the compensator's design spec, else
        +-2 %, +-3 deg).
    j2_aligned_max : float, optional
        J2 after the J1 delay that a force history (no multisine) must stay within for a
        pass (None: such runs are scored, not judged).
    """

    spec: Spec | None = None
    j2_aligned_max: float | None = None


@dataclass(frozen=True)
class CampaignConfig:
    """The settings of ``campaign.toml``."""

    name: str = ""
    identify: IdentifyOptions = IdentifyOptions()
    drift: DriftRules = DriftRules()
    force: ForceOptions = ForceOptions()

    def to_toml(self) -> str:
        """The file's text, every default written out (commented where it has none)."""
        d, i, f = self.drift, self.identify, self.force
        band = "# band_hz = [0.5, 20.0]" if i.band_hz is None else f"band_hz = {list(i.band_hz)}"
        rig = '# rig = "lab.toml"' if i.rig is None else f"rig = {_quote(i.rig)}"
        tau = _quote(ROBUSTNESS) if d.tau_s is None else repr(d.tau_s)
        spec = (
            "# spec_magnitude = 0.02\n# spec_phase_deg = 3.0"
            if f.spec is None
            else f"spec_magnitude = {f.spec.magnitude!r}\nspec_phase_deg = {f.spec.phase_deg!r}"
        )
        j2 = (
            "# j2_aligned_max = 0.05"
            if f.j2_aligned_max is None
            else f"j2_aligned_max = {f.j2_aligned_max!r}"
        )
        thresholds = "\n".join(f"{k} = {v!r}" for k, v in d.thresholds.items())
        return (
            f'format = "{FORMAT}"\nname = {_quote(self.name)}\n\n'
            "[identify]  # how identification runs are identified\n"
            f"{band}\ndynamic = {str(i.dynamic).lower()}\n{rig}\n\n"
            "[drift]  # a change is flagged when it exceeds its threshold by `coverage` std\n"
            f"coverage = {d.coverage!r}\n{thresholds}\n"
            f"tau_s = {tau}  # the compensator's robustness range, or seconds\n"
            f"tracking = {str(d.tracking).lower()}\n\n"
            "[force]  # default spec: the one the compensator was designed for\n"
            f"{spec}\n{j2}\n"
        )


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _number(source: str, where: str, value: Any, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{source}: {where} = {value!r}: must be a number")
    x = float(value)
    if not math.isfinite(x) or (positive and x <= 0) or x < 0:
        raise InputError(f"{source}: {where} = {value!r}: must be a positive number")
    return x


def _keys(source: str, section: str, table: Any, known: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise InputError(f"{source}: [{section}] must be a table")
    for k in table:
        if k not in known:
            raise InputError(f"{source}: [{section}] unknown key {k!r} (known: {', '.join(known)})")
    return table


def _bool(source: str, where: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise InputError(f"{source}: {where} = {value!r}: must be true or false")
    return value


def parse_config(text: str, source: str = FILE) -> CampaignConfig:
    """Read and validate ``campaign.toml`` text.

    Raises
    ------
    InputError
        Not TOML, another format, an unknown key or a bad value (one line naming it).
    """
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: not a valid TOML file ({exc})") from None
    _keys(source, "top level", d, ("format", "name", "identify", "drift", "force"))
    if d.get("format") != FORMAT:
        raise InputError(f"{source}: format must be {FORMAT!r}, got {d.get('format')!r}")
    name = d.get("name", "")
    if not isinstance(name, str):
        raise InputError(f"{source}: name = {name!r}: must be a string")
    t = _keys(source, "identify", d.get("identify", {}), ("band_hz", "dynamic", "rig"))
    band = t.get("band_hz")
    if band is not None:
        if not isinstance(band, list) or len(band) != 2:
            raise InputError(f"{source}: [identify] band_hz = {band!r}: must be [F_LO, F_HI]")
        lo = _number(source, "[identify] band_hz", band[0], positive=False)
        hi = _number(source, "[identify] band_hz", band[1])
        if not lo < hi:
            raise InputError(f"{source}: [identify] band_hz = {band!r}: must increase")
        band = (lo, hi)
    rig = t.get("rig")
    if rig is not None and not isinstance(rig, str):
        raise InputError(f"{source}: [identify] rig = {rig!r}: must be a file name or a rig name")
    identify = IdentifyOptions(
        band, _bool(source, "[identify] dynamic", t.get("dynamic", True)), rig
    )
    t = _keys(
        source, "drift", d.get("drift", {}), ("coverage", "tau_s", "tracking", *DEFAULT_THRESHOLDS)
    )
    thresholds = {
        k: _number(source, f"[drift] {k}", t.get(k, v)) for k, v in DEFAULT_THRESHOLDS.items()
    }
    tau = t.get("tau_s", ROBUSTNESS)
    tau_s = None if tau == ROBUSTNESS else _number(source, "[drift] tau_s", tau)
    drift = DriftRules(
        thresholds,
        tau_s,
        _number(source, "[drift] coverage", t.get("coverage", 2.0), positive=False),
        _bool(source, "[drift] tracking", t.get("tracking", True)),
    )
    t = _keys(
        source, "force", d.get("force", {}), ("spec_magnitude", "spec_phase_deg", "j2_aligned_max")
    )
    spec = None
    if "spec_magnitude" in t or "spec_phase_deg" in t:
        spec = Spec(
            _number(source, "[force] spec_magnitude", t.get("spec_magnitude", Spec().magnitude)),
            _number(source, "[force] spec_phase_deg", t.get("spec_phase_deg", Spec().phase_deg)),
        )
    j2 = t.get("j2_aligned_max")
    force = ForceOptions(
        spec, None if j2 is None else _number(source, "[force] j2_aligned_max", j2)
    )
    return CampaignConfig(name, identify, drift, force)


def load_config(directory: str | os.PathLike) -> CampaignConfig:
    """``DIRECTORY/campaign.toml``.

    Raises
    ------
    InputError
        The directory is not a campaign (no ``campaign.toml``), or the file is invalid.
    """
    path = Path(directory) / FILE
    if not path.is_file():
        raise InputError(
            f"{directory} is not a campaign directory (no {FILE}); start one with"
            " `forcetune campaign add DIRECTORY LOG ...`"
        )
    regular_file(path, "campaign settings")
    try:
        text = path.read_text("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file") from None
    return parse_config(text, str(path))
