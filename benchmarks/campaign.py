"""The synthetic test campaign of issue 22: drift found at the right runs, throughput by
executor, the Dask path bit for bit, a re-run with nothing new.

The campaign (``tests/campaignsynth.py``, ``SyntheticCampaign()``): 200 two-minute
identification logs of the paper rig's case 1 made with the simulator (1024 Hz multisine,
0.5-20 Hz, 3 transient + 12 measured periods of 8 s), a slowly softening structure (``f_n``
down 8 % over the campaign, the damping ratio doubling) and at run 140 a step in the
inner-loop delay (the P gain 10 % lower: +0.61 ms), the compensator tuned on run 1 and a
force multisine with it after every 25th run (8 force runs).  Built once into
``benchmarks/.cache/campaign/`` (``--rebuild`` to make it again).

Printed, in one run:

1. every change against the run where the simulator's truth says it happened (the first
   run beyond the threshold, and the first beyond it by twice the change's standard
   deviation: a change within the noise cannot be told from none), and the parameters that
   do not change (``m_st``, ``k_lc``) never flagged;
2. throughput: runs processed per second from an empty cache, serial and with the local
   default (a process pool, one worker per core), side by side;
3. a ``LocalCluster`` of 2 workers started here, the campaign run through the command line's
   ``--scheduler`` path: its cached records compared with the serial ones, bit for bit;
4. ``forcetune campaign run`` with nothing new, as a command (start-up included), against
   the target of 5 s.

Run: ``python benchmarks/campaign.py [--runs 200] [--rebuild]`` (load average printed).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from campaignsynth import SyntheticCampaign, build_campaign, expected_windows, true_changes  # noqa: E402

from forcetune.compensator import load_coefficients  # noqa: E402
from forcetune.parallel import ExecutorOptions  # noqa: E402
from forcetune.pipeline.campaign import run_campaign  # noqa: E402

FORCETUNE = Path(sys.executable).with_name("forcetune")


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def fresh_copy(src: Path, dst: Path) -> Path:
    """The campaign's settings, registry and compensators, without its cache."""
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for name in ("campaign.toml", "runs.json"):
        shutil.copy(src / name, dst / name)
    shutil.copytree(src / "compensators", dst / "compensators")
    return dst


def records(directory: Path) -> dict[str, dict]:
    """Cached records by key, without when each model was made (not a result)."""
    out = {}
    for p in (directory / "cache").glob("*.json"):
        if p.name != "hashes.json":
            d = json.loads(p.read_text())
            if "model" in d:
                d["model"]["provenance"].pop("created", None)
            out[p.name] = d
    return out


def build(args) -> tuple[Path, object]:
    root = HERE / ".cache" / f"campaign-{args.runs}"
    design = SyntheticCampaign(runs=args.runs, step_run=round(0.7 * args.runs))
    done = root / "built.json"
    if args.rebuild and root.exists():
        shutil.rmtree(root)
    if not done.exists():
        t = time.perf_counter()
        print(f"building {args.runs} runs into {root} (load {load()}) ...", flush=True)
        built = build_campaign(design, root / "campaign", root / "logs", executor=ExecutorOptions())
        done.write_text(json.dumps({"coefficients": str(built.coefficients)}))
        print(f"built in {time.perf_counter() - t:.0f} s", flush=True)
    return root, design


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="identification runs")
    parser.add_argument("--rebuild", action="store_true", help="simulate the logs again")
    parser.add_argument(
        "--build-only", action="store_true", help="make the campaign, measure nothing"
    )
    args = parser.parse_args()
    root, design = build(args)
    if args.build_only:
        return
    src = root / "campaign"
    coefficients = load_coefficients(json.loads((root / "built.json").read_text())["coefficients"])

    print(f"\nload average before: {load()}")
    timings = {}
    results = {}
    for name, ex in (("serial", ExecutorOptions(backend="serial")), ("local", ExecutorOptions())):
        d = fresh_copy(src, root / f"run-{name}")
        t = time.perf_counter()
        results[name] = run_campaign(d, executor=ex)
        timings[name] = time.perf_counter() - t
    n = len(results["serial"].runs)
    assert not results["serial"].failed, [r.failure for r in results["serial"].failed]
    r = results["serial"]

    # 1. Drift against the truth.
    ident = [x for x in r.runs if x.kind == "identification"]
    lines = np.array(ident[0].record["model"]["frf"]["inner_loop"]["f_hz"])
    truth = true_changes(design, coefficients, lines)
    windows = expected_windows(truth, r.drift.to_dict())
    flagged = {f.parameter: [x.id for x in ident].index(f.run.run_id) + 1 for f in r.drift.flags}
    print(
        f"\n{design.runs} identification runs, {n - len(ident)} force runs; truth: f_n"
        f" -{100 * design.f_n_drop:g} %, zeta x{design.zeta_factor:g}, P gain x{design.step_gain:g}"
        f" from run {design.step_run}"
    )
    print(
        f"{'change':10} {'truth: first run beyond':>24} {'.. beyond by 2 std':>19} {'flagged at':>11}  ok"
    )
    ok_all = True
    for name in ("f_n", "zeta", "k_st", "m_st", "k_lc", "tau_s", "tracking"):
        w, got = windows[name], flagged.get(name)
        ok = got is None if w is None else (got is not None and w[0] <= got <= w[1])
        ok_all &= ok
        lo, hi = ("never", "") if w is None else (str(w[0]), str(w[1]))
        print(f"{name:10} {lo:>24} {hi:>19} {got or '-':>11}  {'yes' if ok else 'NO'}")
    print(f"every change at the right run: {'yes' if ok_all else 'NO'}")
    for f in r.drift.flags:
        print(f"  {f.describe()}")

    # 2. Throughput.
    print(f"\nfrom an empty cache, {n} runs (load average after: {load()}):")
    for name in ("serial", "local"):
        print(
            f"  {name:7} {results[name].executor:28} {timings[name]:7.1f} s"
            f"  {n / timings[name]:5.2f} runs/s"
        )
    print(f"  local default vs serial: {timings['serial'] / timings['local']:.2f}x")
    same_local = records(root / "run-local") == records(root / "run-serial")
    print(f"  local records equal to serial, bit for bit: {same_local}")

    # 3. The --scheduler path on a LocalCluster of 2 workers.
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        d = fresh_copy(src, root / "run-dask")
        t = time.perf_counter()
        p = subprocess.run(
            [str(FORCETUNE), "campaign", "run", str(d), "--scheduler", c.scheduler_address, "--json"],
            capture_output=True, text=True,
        )  # fmt: skip
        dt = time.perf_counter() - t
    s = json.loads(p.stdout)
    same = records(d) == records(root / "run-serial")
    print(
        f"\nforcetune campaign run --scheduler {c.scheduler_address} (LocalCluster, 2 workers):"
        f" exit {p.returncode}, {len(s['processed'])} processed in {dt:.1f} s"
        f" ({n / dt:.2f} runs/s); records equal to serial, bit for bit: {same}"
    )

    # 4. Nothing new.
    times = []
    for _ in range(3):
        t = time.perf_counter()
        p = subprocess.run(
            [str(FORCETUNE), "campaign", "run", str(root / "run-serial"), "--json"],
            capture_output=True, text=True,
        )  # fmt: skip
        times.append(time.perf_counter() - t)
        s = json.loads(p.stdout)
    print(
        f"\nforcetune campaign run with nothing new ({s['cached']} cached, {len(s['processed'])}"
        f" processed): {min(times):.2f} s best of 3, {max(times):.2f} s worst (target 5 s;"
        f" load {load()})"
    )


if __name__ == "__main__":
    main()
