"""The result of a verification and its file, ``forcetune.verify/1`` (``verify.json``)."""

from __future__ import annotations

import datetime as _dt
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcetune import __version__
from forcetune.compensator import Coefficients
from forcetune.compensator.prediction import Spec
from forcetune.excitation import Multisine
from forcetune.fileio import jsonable
from forcetune.rig import Rig
from forcetune.verify.check import ForceCheck, ForceRun
from forcetune.verify.history import HistoryCheck
from forcetune.verify.perturb import EnsembleCheck
from forcetune.verify.plan import ForcePlan

FORMAT = "forcetune.verify/1"


#: Log files written with ``out_dir``, by run.
LOG_FILES = {
    "compensated_multisine": "force-multisine.mcap",
    "compensated_random": "force-random.mcap",
    "baseline_multisine": "baseline-multisine.mcap",
    "baseline_random": "baseline-random.mcap",
}


#: Logs of a force history's runs (``history``), by role.
HISTORY_LOG_FILES = {
    "history_tuned": "history-tuned.mcap",
    "history_c2_one": "history-c2one.mcap",
    "history_zero_delay_drive": "history-drive.mcap",
    "history_iterated_drive": "history-iterated.mcap",
}


@dataclass(frozen=True, eq=False)
class VerifyResult:
    """What :func:`verify` found.

    Attributes
    ----------
    coefficients : Coefficients
    coefficients_file : dict
        ``file`` (name) and ``sha256`` of the coefficient file.
    baseline_coefficients : Coefficients
        The ``C2 = 1`` law run side by side.
    rig : Rig
    spec : Spec
    band_hz : (float, float)
    designed_delay_s : float or None
        ``tau_d`` the phase is judged against, s.
    delay_source : str
        ``coefficient file``, ``fitted`` (minimax fit of the measured phase) or ``none``
        (no designed delay and no measurement to fit one to).
    compensated, baseline : ForceCheck
        Linear simulator.
    nonlinear : dict of str to ForceCheck, optional
        ``compensated`` and ``baseline`` on the nonlinear simulator.
    ensemble : EnsembleCheck, optional
    plan, random_plan : ForcePlan
        Peak force of the multisine and of the random force.
    exact : dict
        The simulator's exact linear ``f/f_des`` (at the lines, and between them).
    seed : int
    noise : bool
    history : HistoryCheck, optional
        A force history played every way (:mod:`forcetune.verify.history`).
    warnings : list of str
    files : list of Path
    wall_s : float
    """

    coefficients: Coefficients
    coefficients_file: dict[str, Any]
    baseline_coefficients: Coefficients
    rig: Rig
    spec: Spec
    band_hz: tuple[float, float]
    designed_delay_s: float | None
    delay_source: str
    compensated: ForceCheck
    baseline: ForceCheck
    nonlinear: dict[str, ForceCheck] | None
    ensemble: EnsembleCheck | None
    plan: ForcePlan
    random_plan: ForcePlan
    exact: dict[str, Any]
    seed: int
    noise: bool
    history: HistoryCheck | None = None
    warnings: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    wall_s: float = float("nan")

    @property
    def passed(self) -> bool:
        """The verdict: compensated runs meet the spec, and every asked criterion holds."""
        ok = self.compensated.passed
        if self.nonlinear is not None:
            ok = ok and self.nonlinear["compensated"].passed
        if self.ensemble is not None and self.ensemble.passed is not None:
            ok = ok and self.ensemble.passed
        return bool(ok)

    @property
    def runs(self) -> dict[str, ForceRun]:
        """The nominal rig's runs by name (``compensated_multisine``, ...)."""
        out = {}
        for prefix, checks in (("", self._linear), ("nonlinear_", self.nonlinear or {})):
            for label, check in checks.items():
                out[f"{prefix}{label}_multisine"] = check.multisine
                if check.random is not None:
                    out[f"{prefix}{label}_random"] = check.random
        return out

    @property
    def _linear(self) -> dict[str, ForceCheck]:
        return {"compensated": self.compensated, "baseline": self.baseline}

    def reasons(self) -> list[str]:
        """Why the verification failed (empty when it passed)."""
        out = []
        checks = [("", self.compensated)]
        if self.nonlinear is not None:
            checks.append(("nonlinear simulator: ", self.nonlinear["compensated"]))
        for where, c in checks:
            t = c.multisine.tracking
            if t is not None and t.spec_ratio > 1.0:
                out.append(
                    f"{where}f/f_des outside the spec (+-{100 * self.spec.magnitude:g} %,"
                    f" +-{self.spec.phase_deg:g} deg): |f/f_des| {t.magnitude_min:.4f} at"
                    f" {t.magnitude_min_hz:g} Hz to {t.magnitude_max:.4f} at"
                    f" {t.magnitude_max_hz:g} Hz, phase error up to {t.phase_error_max_deg:.3g} deg"
                )
            out += [where + f for f in c.failures]
        e = self.ensemble
        if e is not None and e.passed is False:
            out.append(
                f"perturbed rigs: {int(e.passed_each.sum())} of {e.n} pass"
                f" ({100 * e.pass_fraction:.0f} %), the rule asks {100 * e.pass_rule:.0f} %"
            )
        return out

    def _excitations(self) -> dict[str, Any]:
        ms, rnd = self.compensated.multisine.excitation, self.compensated.random
        d = {"multisine": _excitation_summary(ms, self.plan)}
        if rnd is not None:
            d["random"] = _excitation_summary(rnd.excitation, self.random_plan)
        return d

    def summary(self) -> dict[str, Any]:
        """What ``verify --json`` prints: :meth:`to_dict` without the FRF arrays."""
        d = self.to_dict()
        d.pop("frf")
        return d

    def to_dict(self) -> dict[str, Any]:
        """The ``forcetune.verify/1`` result (``verify.json``), JSON-ready."""
        comp = self.compensated.summary()
        d: dict[str, Any] = {"format": FORMAT, "pass": self.passed}
        for key in ("band_hz", "magnitude_min", "magnitude_max", "phase_error_max_deg",
                    "nrms_error", "peak_error", "delay_ms"):  # fmt: skip
            d[key] = comp.pop(key)
        d["band_hz"] = list(self.band_hz)
        d.update(comp)
        d["reasons"] = self.reasons()
        d["spec"] = {
            "magnitude_tolerance": self.spec.magnitude,
            "phase_tolerance_deg": self.spec.phase_deg,
            "designed_delay_s": self.designed_delay_s,
            "designed_delay_source": self.delay_source,
            "band_hz": list(self.band_hz),
        }
        d["baseline"] = self.baseline.summary()
        d["nonlinear"] = (
            None
            if self.nonlinear is None
            else {
                **self.nonlinear["compensated"].summary(),
                "baseline": self.nonlinear["baseline"].summary(),
            }
        )
        d["rig"] = {
            "name": self.rig.name,
            "source": self.rig.source,
            "sha256": hashlib.sha256(self.rig.to_toml().encode("utf-8")).hexdigest(),
        }
        d["coefficients"] = dict(self.coefficients_file)
        d["sample_rate_hz"] = self.rig.controller.outer_rate_hz
        d["seed"] = self.seed
        d["noise"] = self.noise
        d["excitation"] = self._excitations()
        d["exact_linear"] = self.exact
        d["perturb"] = None if self.ensemble is None else self.ensemble.to_dict()
        d["history"] = None if self.history is None else self.history.to_dict()
        d["frf"] = {}
        for prefix, checks in (("", self._linear), ("nonlinear_", self.nonlinear or {})):
            for label, check in checks.items():
                frf = check.multisine.frf
                d["frf"][prefix + label] = None if frf is None else frf.to_dict()
        written = {Path(f).name for f in self.files}
        names = {**log_names(self.nonlinear is not None), **HISTORY_LOG_FILES}
        logs = {k: v for k, v in names.items() if v in written}
        d["logs"] = logs or None
        d["warnings"] = list(self.warnings)
        d["toolkit_version"] = __version__
        d["created"] = (
            _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")
        )
        d["wall_s"] = self.wall_s
        d["files"] = [str(f) for f in self.files]
        return jsonable(d)


def _excitation_summary(ms: Multisine, plan: ForcePlan) -> dict[str, Any]:
    return {
        "id": ms.id,
        "lines": int(ms.lines.size),
        "f_lo_hz": float(ms.frequencies_hz[0]),
        "f_hi_hz": float(ms.frequencies_hz[-1]),
        "period_s": ms.period_s,
        "periods": ms.periods,
        "transient_periods": ms.transient_periods,
        "duration_s": ms.duration_s,
        "peak_n": ms.peak,
        "rms_n": ms.rms,
        "crest_factor": ms.crest_factor,
        "plan": plan.to_dict(),
    }


def log_names(nonlinear: bool) -> dict[str, str]:
    names = dict(LOG_FILES)
    if nonlinear:
        names.update({f"nonlinear_{k}": f"nonlinear-{v}" for k, v in LOG_FILES.items()})
    return names


def history_role(method: str) -> str:
    """``history_<method>`` with the method's name made an identifier."""
    return "history_" + {"C2 = 1": "c2_one"}.get(method, method.replace(" ", "_").replace("-", "_"))
