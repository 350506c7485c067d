"""Accuracy and honesty of ``identify`` on simulated paper-rig runs, against a lab baseline.

For ``paper-case1`` and ``paper-case2`` with the simulator's default sensor noise, the
reference multisine (0.5-20 Hz, 8 s period, 1 transient + 4 measured periods) is simulated
with 50 seeds.  Each run is identified by

* ``forcetune``: :func:`forcetune.pipeline.identify.identify` (period-averaged spectra,
  errors-in-variables ML fits with the transient term, joint covariance);
* the **baseline** labs use today: Welch H1 estimates with Hann windows (16 s segments,
  50 % overlap) on the same 32 s of measured data, at the excited lines, then linear
  least squares of ``1/H1 = k - m w^2 + j c w`` (each equation divided by ``|1/H1|``,
  i.e. relative errors: the baseline's best shot), ``k_LC`` as the mean of
  ``Re H1(f/(x_p - x_st))``, and the delay from the least-squares phase slope of
  ``H1(x_p/x_cmd)``; standard errors from the ordinary least-squares residuals.

Printed side by side for every parameter: the median and 95th-percentile relative error
against the rig file's truth, the fraction of runs within the issue's target, and the
coverage of the reported 95 % intervals (target 90-98 %).  Then the inner-loop models
against the simulator's own inner-loop FRF over 0.5-20 Hz (target 1 % and 1 degree, case
2), and the wall time of one ``identify`` on a 10-minute log (target 2 s).

Run: ``python benchmarks/identify_accuracy.py [--reps 200] [--scheduler ADDRESS | --workers N
| --serial]``.  The seeded runs are independent work items spread by
:func:`forcetune.parallel.run_map` (a local process pool by default, a Dask cluster with
``--scheduler``); each carries its own seed, so the figures are the same on any executor.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.signal import csd, welch

from forcetune import parallel
from forcetune.excitation import design_multisine
from forcetune.pipeline.identify import identify
from forcetune.rig import load_rig
from forcetune.simulator import simulate
from forcetune.simulator.response import true_parameters

PARAMS = ("tau_s", "m_st", "c_st", "k_st", "zeta", "k_lc")
#: Targets of issue 5 (fraction of the truth), by case; tau has none of its own.
TARGETS = {
    1: {"m_st": 0.003, "k_st": 0.003, "k_lc": 0.005, "zeta": 0.05},
    2: {"m_st": 0.003, "k_st": 0.003, "k_lc": 0.005, "zeta": 0.02},
}
Z95 = 1.959963984540054


def reference_excitation(periods: int = 4):
    return design_multisine(
        sample_rate_hz=1024.0,
        period_s=8.0,
        band_hz=(0.5, 20.0),
        periods=periods,
        transient_periods=1,
        seed=0,
    )


def truth(rig, ms) -> dict[str, float]:
    """The rig file's parameters, and the pure delay that best fits the true inner loop
    (:func:`forcetune.simulator.response.true_parameters` at the excited lines)."""
    return true_parameters(rig, ms.frequencies_hz)


def ours(log) -> tuple[dict[str, float], dict[str, float], object]:
    model = identify([log]).model
    st, sd = model.structure, model.structure.std
    est = {
        "tau_s": model.inner_loop.tau_s,
        "m_st": st.m_st,
        "c_st": st.c_st,
        "k_st": st.k_st,
        "zeta": st.zeta,
        "k_lc": model.compliance.k_lc,
    }
    std = {
        "tau_s": model.inner_loop.tau_std_s,
        "m_st": sd["m_st"],
        "c_st": sd["c_st"],
        "k_st": sd["k_st"],
        "zeta": sd["zeta"],
        "k_lc": model.compliance.k_lc_std,
    }
    return est, std, model


def baseline(log, ms) -> tuple[dict[str, float], dict[str, float]]:
    """Welch H1 (Hann, 16 s segments, 50 % overlap) + linear least squares."""
    fs = ms.sample_rate_hz
    # The same data: locate the excitation as identify does, take the measured periods.
    from forcetune.sysid.frf import locate_excitation

    names = ["x_cmd", "x_p", "x_st", "f"]
    _, _, values = log.aligned(names)
    sig = dict(zip(names, values, strict=True))
    start = locate_excitation(sig["x_cmd"], ms).start
    lo = start + ms.measured_start
    hi = start + ms.measured_stop
    sig = {k: v[lo:hi] for k, v in sig.items()}
    nper = int(16 * fs)
    kw = {"fs": fs, "window": "hann", "nperseg": nper, "noverlap": nper // 2}

    def h1(x, y):
        f, sxy = csd(x, y, **kw)
        _, sxx = welch(x, **kw)
        with np.errstate(invalid="ignore", divide="ignore"):
            return f, sxy / sxx

    f, h_st = h1(sig["f"], sig["x_st"])
    # The Welch bins at the excited lines (every other bin of a 16 s segment): between
    # them a multisine has only leakage and noise, which would be unfair to the baseline.
    keep = np.isin(np.round(f / ms.frequency_resolution_hz, 6), ms.lines)
    f, h_st = f[keep], h_st[keep]
    w = 2 * np.pi * f
    d = 1 / h_st  # f / x_st = k - m w^2 + j c w
    # Each line's equation divided by |d|: relative errors, so that the mass line at
    # 20 Hz (|d| ~ 1e6 N/m) does not swamp the stiffness line at 0.5 Hz (~3e4 N/m).
    rel = 1 / np.abs(d)
    a = np.zeros((2 * f.size, 3))
    a[: f.size, 0] = rel
    a[: f.size, 1] = -(w**2) * rel
    a[f.size :, 2] = w * rel
    b = np.concatenate([d.real * rel, d.imag * rel])
    coef, *_ = np.linalg.lstsq(a, b, rcond=None)
    k, m, c = coef
    dof = b.size - 3
    s2 = float(np.sum((b - a @ coef) ** 2)) / dof
    cov = s2 * np.linalg.inv(a.T @ a)
    z = c / (2 * np.sqrt(k * m))
    grad = np.array([-z / (2 * k), -z / (2 * m), z / c])  # d zeta / d (k, m, c)
    _, h_c = h1(sig["x_p"] - sig["x_st"], sig["f"])
    kc = h_c[keep].real
    _, h_il = h1(sig["x_cmd"], sig["x_p"])
    ph = np.unwrap(np.angle(h_il[keep]))
    tau = -float(np.sum(w * ph) / np.sum(w * w))
    s2_tau = float(np.sum((ph + w * tau) ** 2)) / (w.size - 1)
    est = {"tau_s": tau, "m_st": m, "c_st": c, "k_st": k, "zeta": z, "k_lc": float(kc.mean())}
    std = {
        "tau_s": float(np.sqrt(s2_tau / np.sum(w * w))),
        "m_st": float(np.sqrt(cov[1, 1])),
        "c_st": float(np.sqrt(cov[2, 2])),
        "k_st": float(np.sqrt(cov[0, 0])),
        "zeta": float(np.sqrt(grad @ cov @ grad)),
        "k_lc": float(kc.std(ddof=1) / np.sqrt(kc.size)),
    }
    return est, std


def inner_loop_errors(model, rig) -> dict[str, tuple[float, float]]:
    from forcetune.simulator.response import inner_loop_frf

    f = np.arange(0.5, 20.0 + 1e-9, 0.01)
    true = inner_loop_frf(rig, f)
    out = {}
    if model.inner_loop_dynamic is not None:
        f0 = np.array([0.01, 0.02])
        ph = np.unwrap(np.angle(inner_loop_frf(rig, f0)))
        true_lf = -float(np.diff(ph)[0] / (2 * np.pi * np.diff(f0)[0]))
        out["low_frequency_delay"] = (
            model.inner_loop_dynamic.params["low_frequency_delay_s"],
            true_lf,
        )
    for name, m in (("delay", model.inner_loop), ("delay-rational", model.inner_loop_dynamic)):
        if m is None:
            continue
        q = m.response(f) / true
        out[name] = (
            float(np.max(np.abs(np.abs(q) - 1))),
            float(np.degrees(np.max(np.abs(np.angle(q))))),
        )
    return out


def one_run(item: tuple) -> dict:
    """One seeded run of a case, identified both ways (a work item of ``run_map``)."""
    case, seed, ms = item
    rig = load_rig(f"paper-case{case}")
    log = simulate(rig, ms, seed=seed).log
    est, std, model = ours(log)
    b_est, b_std = baseline(log, ms)
    return {
        "ours": {p: (est[p], std[p]) for p in PARAMS},
        "baseline": {p: (b_est[p], b_std[p]) for p in PARAMS},
        "inner_loop": inner_loop_errors(model, rig),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--reps", type=int, default=200, help="seeded runs per case (0: timing only)"
    )
    parser.add_argument("--first-seed", type=int, default=0, help="seeds first-seed ... + reps - 1")
    parser.add_argument("--no-timing", action="store_true", help="skip the 10-minute log")
    parallel.add_arguments(parser)
    args = parser.parse_args()
    executor = parallel.from_arguments(args)

    ms = reference_excitation()
    seeds = range(args.first_seed, args.first_seed + args.reps)
    for case in (1, 2) if args.reps > 0 else ():
        rig = load_rig(f"paper-case{case}")
        true = truth(rig, ms)
        rows = {"ours": {p: [] for p in PARAMS}, "baseline": {p: [] for p in PARAMS}}
        mapped = parallel.run_map(one_run, [(case, s, ms) for s in seeds], executor=executor)
        for o in mapped.failures:
            raise SystemExit(f"paper-case{case}, seed {seeds[o.index]}: {o.error}")
        il_err = []
        for v in mapped.values():
            for method in ("ours", "baseline"):
                for p in PARAMS:
                    rows[method][p].append(v[method][p])
            il_err.append(v["inner_loop"])
        elapsed = mapped.wall_s
        true_all = true
        # Binomial spread of a coverage estimate from this many runs, at 95 % coverage.
        spread = 100 * Z95 * np.sqrt(0.95 * 0.05 / args.reps)
        print(
            f"\npaper-case{case}: {args.reps} seeded runs (seeds {args.first_seed}-"
            f"{args.first_seed + args.reps - 1}, {elapsed:.0f} s on {mapped.executor}); a true"
            " 95 % coverage reads"
            f" as 95 +- {spread:.0f} % from {args.reps} runs"
        )
        print(
            f"{'parameter':10} {'method':9} {'median err':>11} {'95% err':>9} {'target':>8}"
            f" {'within':>7} {'95% CI covers':>14} {'median std':>11}"
        )
        for p in PARAMS:
            for method in ("ours", "baseline"):
                vals = np.array(rows[method][p])
                err = np.abs(vals[:, 0] / true_all[p] - 1)
                cover = np.abs(vals[:, 0] - true_all[p]) <= Z95 * vals[:, 1]
                target = TARGETS[case].get(p)
                within = "-" if target is None else f"{100 * np.mean(err <= target):.0f} %"
                tgt = "-" if target is None else f"{100 * target:g} %"
                note = " (vs LS delay of the true FRF)" if p == "tau_s" else ""
                print(
                    f"{p:10} {method:9} {100 * np.median(err):10.3f}% {100 * np.percentile(err, 95):8.3f}%"
                    f" {tgt:>8} {within:>7} {100 * np.mean(cover):13.0f}%"
                    f" {100 * np.median(vals[:, 1] / np.abs(vals[:, 0])):10.3f}%{note}"
                )
        lf = [e.get("low_frequency_delay") for e in il_err if e.get("low_frequency_delay")]
        if lf:
            lf = np.array(lf)
            print(
                f"inner loop low-frequency delay (delay-rational): median {1e3 * np.median(lf[:, 0]):.4f} ms"
                f" vs the simulator's {1e3 * lf[0, 1]:.4f} ms"
            )
        for kind in ("delay", "delay-rational"):
            errs = np.array([e[kind] for e in il_err if kind in e])
            if errs.size:
                print(
                    f"inner loop {kind:15}: vs simulator's true FRF 0.5-20 Hz, worst of runs"
                    f" {100 * errs[:, 0].max():.3f} % and {errs[:, 1].max():.3f} deg"
                    f" (median {100 * np.median(errs[:, 0]):.3f} %, {np.median(errs[:, 1]):.3f} deg);"
                    " target 1 % and 1 deg"
                )
    if not args.no_timing:
        rig = load_rig("paper-case2")
        long_ms = reference_excitation(periods=73)  # 1 + 73 periods of 8 s: 10 minutes
        log = simulate(rig, long_ms, seed=0).log
        duration = log.signals["x_p"].duration_s
        times = []
        for _ in range(3):
            t = time.perf_counter()
            identify([log])
            times.append(time.perf_counter() - t)
        print(
            f"\nidentify on a {duration / 60:.1f}-minute 1024 Hz log: best of 3"
            f" {min(times):.2f} s (target 2 s)"
        )


if __name__ == "__main__":
    main()
