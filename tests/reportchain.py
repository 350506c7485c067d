"""A short simulated test for the report tests: excite -> simulate -> identify -> tune ->
force runs (compensated and C2 = 1, multisine and random) -> a ``forcetune.verify/1`` file.

tune here is today's predictive form alone (the report needs some compensator; the robust
synthesis takes 6-40 s a design), written whatever its checks say: on the short test's
model of paper-case2 it tracks within the spec, but is refused as worse than C2 = 1 by half
a per cent near 10 Hz.

Everything is short (2 s periods, a few periods) so that the whole chain takes a few
seconds.  The verify file is built here in the layout of ``notes/verify-format.md`` from
the simulated force runs (``forcetune verify`` writes it in real use).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt

from forcetune import __version__
from forcetune.compensator import c2_one
from forcetune.compensator.options import TuneOptions
from forcetune.compensator.prediction import Spec, tracking_error
from forcetune.excitation import design_multisine
from forcetune.logs import read_log, write_log
from forcetune.pipeline.identify import identify
from forcetune.pipeline.tune import design
from forcetune.report.gather import analyse_log
from forcetune.rig import load_rig
from forcetune.simulator import simulate
from forcetune.verify.tracking import tracking_indices

SHORT = dict(period_s=2.0, band_hz=(0.5, 20.0), phase_method="schroeder", fade_s=1.0)
SPEC = Spec(0.02, 3.0)
RIG = "paper-case2"


@dataclass
class Chain:
    dir: Path
    position: Path
    model: Path
    coeffs: Path
    verify: Path
    force_logs: dict[str, Path]


def random_force(n: int, rms: float, seed: int, fs: float = 1024.0) -> np.ndarray:
    """Band-limited (20 Hz) random force history with raised-cosine ends, N."""
    x = np.random.default_rng(seed).standard_normal(n)
    x = sosfiltfilt(butter(4, 20.0, fs=fs, output="sos"), x)
    ramp = int(0.5 * fs)
    w = np.ones(n)
    w[:ramp] = 0.5 - 0.5 * np.cos(np.pi * np.arange(ramp) / ramp)
    w[-ramp:] = w[:ramp][::-1]
    return x * w * rms / np.std(x)


def _result(log, tau_d: float) -> dict:
    e = analyse_log(log)
    out = {}
    if e.force_frf is not None:
        t = tracking_error(e.force_frf.f_hz, e.force_frf.h, tau_d, SPEC)
        out = {
            "pass": bool(t.spec_ratio <= 1.0),
            "magnitude_min": t.magnitude_min,
            "magnitude_max": t.magnitude_max,
            "phase_error_max_deg": t.phase_error_max_deg,
        }
    return out, e


def build_chain(
    d: Path,
    rig_name: str = RIG,
    grid: str = "full",
    period_s: float = 2.0,
    periods: int = 3,
    random_s: float = 6.0,
) -> Chain:
    """Write the files of a test into ``d`` (default: short; the demo's size is 8 s
    periods, 4 measured, and a minute of random force)."""
    rig = load_rig(rig_name)
    short = {**SHORT, "period_s": period_s}
    ms = design_multisine(periods=periods, transient_periods=1, grid=grid, **short)
    position = write_log(simulate(rig, ms, seed=1).log, d / "position.mcap")
    result = identify([read_log(position)])
    model_path = result.model.save(d / "model.json")
    tuned = design(result.model, TuneOptions(form="predictive", mc_draws=0), rig=rig,
                   model_source=model_path, force=True)  # fmt: skip
    coeffs_path = tuned.coefficients.save(d / "coeffs.json")
    tau_d = float(tuned.coefficients.delay["designed_delay_s"])
    baseline = c2_one(result.model.compliance.k_lc, 1024.0)
    fms = design_multisine(kind="force", peak=60.0, periods=periods, transient_periods=1, **short)
    rnd = random_force(round(random_s * 1024), 15.0, seed=5)
    vdir = d / "verify"
    vdir.mkdir()
    logs, runs = {}, {}
    for prefix, coeffs in (("compensated", tuned.coefficients), ("baseline", baseline)):
        for kind, drive in (("multisine", fms), ("random", rnd)):
            sim = simulate(rig, drive, mode="force", coefficients=coeffs, seed=3)
            name = f"{prefix}-{kind}.mcap"
            write_log(sim.log, vdir / name)
            logs[f"{prefix}_{kind}"] = name
            runs[(prefix, kind)] = sim.log
    summary, frf = {}, {}
    for prefix in ("compensated", "baseline"):
        res, e = _result(runs[(prefix, "multisine")], tau_d)
        frf[prefix] = e.force_frf.to_dict()
        fs, _, (f_des, f) = runs[(prefix, "random")].aligned(["f_des", "f"])
        j = tracking_indices(f, f_des, fs, periodic=False)
        summary[prefix] = {
            **res,
            "nrms_error": j.nrms_error,
            "peak_error": j.peak_error,
            "delay_ms": j.delay_ms,
            "nrms_error_aligned": j.nrms_error_aligned,
            "peak_error_aligned": j.peak_error_aligned,
        }
    rig_text = rig.to_toml().encode()
    doc = {
        "format": "forcetune.verify/1",
        **summary["compensated"],
        "band_hz": [0.5, 20.0],
        "spec": {
            "magnitude_tolerance": SPEC.magnitude,
            "phase_tolerance_deg": SPEC.phase_deg,
            "designed_delay_s": tau_d,
            "band_hz": [0.5, 20.0],
        },
        "baseline": summary["baseline"],
        "rig": {
            "name": rig.name,
            "source": rig.source,
            "sha256": hashlib.sha256(rig_text).hexdigest(),
        },
        "coefficients": {
            "file": "coeffs.json",
            "sha256": hashlib.sha256(coeffs_path.read_bytes()).hexdigest(),
        },
        "sample_rate_hz": 1024.0,
        "perturb": {
            "n": 12,
            "seed": 0,
            "ranges": {"m_st": 0.03, "k_st": 0.03, "c_st": 0.5},
            "worst_magnitude_error": list(np.linspace(0.004, 0.03, 12)),
            "worst_phase_error_deg": list(np.linspace(0.5, 2.5, 12)),
            "pass_fraction": 11 / 12,
            "percentiles": {"50": 0.012, "95": 0.027},
        },
        "frf": frf,
        "logs": logs,
        "warnings": ["simulated on the linear model"],
        "toolkit_version": __version__,
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }
    verify = vdir / "verify.json"
    verify.write_text(json.dumps(doc, indent=1))
    return Chain(
        d, position, model_path, coeffs_path, verify, {k: vdir / v for k, v in logs.items()}
    )


#: The demo's size (issue 7's size target; issue 14's open-time target).
DEMO_SIZE = dict(period_s=8.0, periods=4, random_s=60.0)


def demo_sized_report(tmp_path_factory) -> tuple[Chain, Path]:
    """The chain of a demo-sized test and its full report, built once per test session.

    Both ``test_report.py`` (size) and ``test_report_browser.py`` (open time) need it; it
    is built into the session's base temporary folder the first time and found there
    the next, so the suite pays for it once.
    """
    from forcetune.pipeline.report import report

    d = tmp_path_factory.getbasetemp() / "demo-sized"
    out = d / "report.html"
    if not out.is_file():
        if d.exists():
            import shutil

            shutil.rmtree(d)
        d.mkdir()
        c = build_chain(d, **DEMO_SIZE)
        report([c.position], out=out, model=c.model, coefficients=c.coeffs, verify=c.verify)
    vdir = d / "verify"
    logs = {
        f"{p}_{k}": vdir / f"{p}-{k}.mcap"
        for p in ("compensated", "baseline")
        for k in ("multisine", "random")
    }
    chain = Chain(d, d / "position.mcap", d / "model.json", d / "coeffs.json",
                  vdir / "verify.json", logs)  # fmt: skip
    return chain, out
