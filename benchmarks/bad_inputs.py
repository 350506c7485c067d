"""Black-box pass over the bad inputs of issue 15: every case as a subprocess of the
installed ``forcetune`` command, with a timeout.

For each case it checks, from outside: no traceback on stderr, no hang (killed at the
timeout), the exit status (2 for bad input, 1 for a stated refusal, 0 where the answer
is a warning), one line on stderr naming the problem (two streams for the warning case:
the JSON on stdout and the warning on stderr), ``--json`` errors as a JSON object on
stdout, and that no file of the working directory changed except those the case is
meant to write (hashes before and after).

Cases that need another user (an unwritable directory, an unreadable input) run as
``nobody`` through ``setpriv`` when this runs as root; the full disk is a 256 KiB tmpfs
mounted for the run (skipped, and said so, where mounting is not allowed).

Run: ``python benchmarks/bad_inputs.py [--timeout 60] [--forcetune PATH]``
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Case:
    name: str
    args: list[str]
    code: int = 2
    json_error: bool = False
    writes: tuple[str, ...] = ()  # files the case may create (a warning case's report)
    as_nobody: bool = False
    needs: str = ""  # "mount" or "setpriv"
    says: str = ""  # text the output (stderr or stdout) must hold


@dataclass
class Outcome:
    case: Case
    code: int | None
    seconds: float
    err: str
    out: str
    changed: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def digest(root: Path) -> dict[str, str]:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and not p.is_symlink():
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
        elif not p.is_dir() and not p.is_symlink():
            out[str(p.relative_to(root))] = "special"
    return out


def run(exe: list[str], case: Case, cwd: Path, timeout: float) -> Outcome:
    before = digest(cwd)
    cmd = exe + case.args
    if case.as_nobody and os.geteuid() == 0:
        cmd = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *cmd]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLCONFIGDIR": str(cwd / ".mpl")}
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
        code, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as exc:
        code, out, err = None, exc.stdout or "", exc.stderr or ""
        out = out.decode() if isinstance(out, bytes) else out
        err = err.decode() if isinstance(err, bytes) else err
    o = Outcome(case, code, time.perf_counter() - t0, err, out)
    after = digest(cwd)
    allowed = set(case.writes) | {k for k in after if k.startswith(".mpl")}
    o.changed = sorted(
        k for k in set(before) | set(after) if before.get(k) != after.get(k) and k not in allowed
    )
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if code is None:
        o.problems.append("hang")
    if "Traceback" in err:
        o.problems.append("traceback")
    if code is not None and code != case.code:
        o.problems.append(f"exit {code} (want {case.code})")
    if case.code != 0 and len(lines) != 1:
        o.problems.append(f"{len(lines)} lines on stderr")
    if case.says and case.says not in err + out:
        o.problems.append(f"does not say {case.says!r}")
    if case.json_error:
        try:
            obj = json.loads(out)
            if obj.get("exit_status") != case.code or not obj.get("error"):
                o.problems.append("bad JSON error object")
        except json.JSONDecodeError:
            o.problems.append("no JSON error on stdout")
    if o.changed:
        o.problems.append("files changed")
    return o


def prepare(exe: list[str], d: Path) -> None:
    """Small valid inputs: a 1 s multisine, its log, a model identified from it, C2 = 1."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}

    def ok(*args: str) -> None:
        subprocess.run(exe + list(args), cwd=d, check=True, capture_output=True, env=env)

    ok("excite", "--period", "1", "--band", "1", "20", "--periods", "2", "--fade", "0.5",
       "--phases", "schroeder", "--format", "csv", "--out", "exc")  # fmt: skip
    ok("simulate", "-e", "exc.json", "--out", "run.mcap")
    ok("identify", "run.mcap", "--out", "model.json")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from forcetune.compensator import c2_one

    c2_one(19440.0, 1024.0).save(d / "c2.json")

    def edited(src: str, dst: str, edit) -> None:
        doc = json.loads((d / src).read_text())
        edit(doc)
        (d / dst).write_text(json.dumps(doc))

    edited("exc.json", "nsamples.json", lambda e: e.update(n_samples=e["n_samples"] + 1024))
    edited("c2.json", "huge-order.json", lambda c: c["G_y"].update(den=[1.0] + [0.0] * 100_000))
    edited(
        "c2.json", "strings.json", lambda c: c["G_r"].update(num=[str(v) for v in c["G_r"]["num"]])
    )
    edited("c2.json", "unstable.json", lambda c: c["G_y"].update(num=[4.0]))
    edited(
        "model.json", "nan-cov.json", lambda m: m["covariance"]["matrix"][1].__setitem__(1, None)
    )
    edited("model.json", "no-frf.json", lambda m: m.pop("frf"))
    data = bytearray((d / "run.mcap").read_bytes())
    from forcetune.logs import read_log

    value = read_log(d / "run.mcap").metadata["integrator"].encode()
    data[data.index(value) + 3] ^= 1
    (d / "flip.mcap").write_bytes(bytes(data))
    os.mkfifo(d / "fifo")
    (d / "ro").mkdir()
    (d / "ro").chmod(0o555)
    shutil.copy(d / "exc.json", d / "unreadable.json")
    (d / "unreadable.json").chmod(0o000)
    os.chmod(d, 0o777)  # nobody may write its own temporary files where a case says so


def cases(full: Path | None) -> list[Case]:
    long_name = "a" * 300 + ".mcap"
    c = [
        Case(
            "rig is /dev/urandom",
            ["simulate", "--rig", "/dev/urandom", "-e", "exc.json", "--out", "o.mcap"],
        ),
        Case("excitation is /dev/zero", ["simulate", "-e", "/dev/zero", "--out", "o.mcap"]),
        Case("rig is a FIFO", ["simulate", "--rig", "fifo", "-e", "exc.json", "--out", "o.mcap"]),
        Case("excitation is a FIFO", ["simulate", "-e", "fifo", "--out", "o.mcap"]),
        Case("log is a FIFO", ["info", "fifo"]),
        Case("identify log is a FIFO", ["identify", "fifo", "--out", "m.json"]),
        Case(
            "excite --periods 1e9",
            ["excite", "--periods", "1000000000", "--out", "big"],
            says="59.6 TiB",
        ),
        Case("excite --period 1e7", ["excite", "--period", "1e7", "--out", "big"], says="GiB"),
        Case("excite --peak 1e300", ["excite", "--peak", "1e300", "--out", "loud"]),
        Case("output name of 300 bytes", ["simulate", "-e", "exc.json", "--out", long_name]),
        Case(
            "verify huge order", ["verify", "huge-order.json", "--rig", "paper-case1", "--out", "v"]
        ),
        Case(
            "verify --perturb 1e8",
            ["verify", "c2.json", "--rig", "paper-case1", "--perturb", "100000000", "--out", "v"],
        ),
        Case(
            "identify --out its --excitation",
            ["identify", "run.mcap", "--excitation", "exc.json", "--out", "exc.json", "--force"],
        ),
        Case("tune --fs nan", ["tune", "model.json", "--fs", "nan", "--out", "t.json"]),
        Case("tune --fs inf", ["tune", "model.json", "--fs", "inf", "--out", "t.json"]),
        Case("tune --fs -1024", ["tune", "model.json", "--fs", "-1024", "--out", "t.json"]),
        Case(
            "coefficient numbers are strings",
            ["verify", "strings.json", "--rig", "paper-case1", "--out", "v"],
        ),
        Case("model covariance NaN", ["tune", "nan-cov.json", "--out", "t.json"]),
        Case("model without FRF", ["tune", "no-frf.json", "--out", "t.json"]),
        Case(
            "report of unstable coefficients",
            [
                "report",
                "run.mcap",
                "--model",
                "model.json",
                "--coeffs",
                "unstable.json",
                "--out",
                "r.html",
                "--json",
            ],
            code=0,
            writes=("r.html",),
            says="closed loop with the model is unstable",
        ),
        Case("excitation n_samples edited", ["simulate", "-e", "nsamples.json", "--out", "o.mcap"]),
        Case(
            "unwritable output directory",
            ["simulate", "-e", "exc.json", "--out", "ro/o.mcap"],
            as_nobody=True,
            needs="setpriv",
        ),
        Case(
            "unreadable input",
            ["simulate", "-e", "unreadable.json", "--out", "o.mcap"],
            as_nobody=True,
            needs="setpriv",
        ),
        Case(
            "flipped byte in integrator metadata",
            ["info", "flip.mcap"],
            code=0,
            says="data-section CRC",
        ),
        Case(
            "--json input error",
            ["simulate", "-e", "missing.json", "--out", "o.mcap", "--json"],
            json_error=True,
        ),
        Case("--json usage error", ["excite", "--periods", "many", "--json"], json_error=True),
        Case("--json unknown option", ["verify", "c2.json", "--bogus", "--json"], json_error=True),
    ]
    if full is not None:
        c += [
            Case("full disk under simulate", ["simulate", "-e", "exc.json", "--out", f"{full}/o.mcap"], needs="mount"),
            Case("full disk under report", ["report", "run.mcap", "--model", "model.json", "--out", f"{full}/r.html"], needs="mount"),
        ]  # fmt: skip
    return c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=60.0)
    beside = Path(sys.executable).with_name("forcetune")  # the interpreter's own install
    default = str(beside) if beside.exists() else shutil.which("forcetune") or "forcetune"
    ap.add_argument("--forcetune", default=default, help="the command to test")
    opts = ap.parse_args()
    exe = [os.path.abspath(opts.forcetune) if os.sep in opts.forcetune else opts.forcetune]
    with tempfile.TemporaryDirectory(prefix="bad-inputs-") as tmp:
        d = Path(tmp) / "work"
        d.mkdir()
        prepare(exe, d)
        full = Path(tmp) / "full"
        full.mkdir()
        mounted = (
            os.geteuid() == 0
            and subprocess.run(
                ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(full)], capture_output=True
            ).returncode
            == 0
        )
        try:
            if mounted:  # fill it, so every write fails for want of room
                with contextlib.suppress(OSError), open(full / "filler", "wb") as fh:
                    while True:
                        fh.write(b"\0" * 65536)
            outcomes = []
            for case in cases(full if mounted else None):
                if case.needs == "setpriv" and os.geteuid() == 0 and not shutil.which("setpriv"):
                    continue
                outcomes.append(run(exe, case, d, opts.timeout))
                for p in (d / "o.mcap", d / "big.json", d / "v"):
                    if p.is_file():
                        p.unlink()
                (d / "r.html").unlink(missing_ok=True)
            leftovers = (
                sorted(p.name for p in full.iterdir() if p.name != "filler") if mounted else []
            )
        finally:
            if mounted:
                subprocess.run(["umount", str(full)], check=False)
    width = max(len(o.case.name) for o in outcomes)
    for o in outcomes:
        code = "hang" if o.code is None else str(o.code)
        first = (o.err.strip().splitlines() or [""])[-1][:110]
        verdict = "ok" if not o.problems else "; ".join(o.problems)
        print(f"{o.case.name:<{width}}  exit {code:>4}  {o.seconds:5.1f} s  {verdict:<12}  {first}")
    tally = {
        "cases": len(outcomes),
        "tracebacks": sum("traceback" in o.problems for o in outcomes),
        "hangs": sum("hang" in o.problems for o in outcomes),
        "unexpected exit status": sum(
            any(p.startswith("exit") for p in o.problems) for o in outcomes
        ),
        "not one line": sum(any("lines on stderr" in p for p in o.problems) for o in outcomes),
        "files changed": sum("files changed" in o.problems for o in outcomes),
        "json errors wrong": sum(any("JSON" in p for p in o.problems) for o in outcomes),
        "ok": sum(not o.problems for o in outcomes),
    }
    print()
    print("  ".join(f"{k}: {v}" for k, v in tally.items()))
    print(f"full disk (tmpfs): {'run' if mounted else 'skipped (cannot mount)'};"
          f" files left on it: {leftovers or 'none'}")  # fmt: skip
    print(f"slowest case: {max(o.seconds for o in outcomes):.1f} s (timeout {opts.timeout:g} s)")


if __name__ == "__main__":
    main()
