"""Damaged logs, every reader, thousands of files: how often each outcome, and no wrong value.

For each format -- forcetune's MCAP layout, per-sample MCAP in JSON, protobuf and ROS 2
CDR (official writers), and CSV through a channel map -- damages the intact file of the
tests (``tests/damage.py``) ``--variants`` times per kind of damage (random seed
``--seed``): truncation at a random byte and a flipped bit anywhere, plus for CSV a cell
replaced by a short string and a line duplicated or swapped.  Each damaged file is read
and checked by the tests' rule: the intact values, the loss stated, or a one-line
refusal; a warning never excuses a different value (CSV: a cell turned into another
valid number is what the file says, ``as-written``).  With ``--identify K``, also runs
``identify`` on K damaged CSV runs: a refusal, or every parameter within 3 std of the
intact log's model (counted as ``exact``), unless the damaged text itself states other
numbers (``as-written``: that file's model is its own).

Prints one row per format and damage: variants, outcomes, violations (must be 0), time.

Run: ``python benchmarks/damaged_logs.py [--variants 1000] [--seed 0] [--identify 50]``
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import damage
import foreignsynth as fs

from forcetune.logs import open_log, read_log
from forcetune.logs.channel_map import load_channel_map, parse_channel_map

DATA = Path(__file__).resolve().parents[1] / "data"
OUTCOMES = ("exact", "lossy", "refused", "as-written")


def _cell(rng: np.random.Generator) -> str:
    alphabet = list('0123456789.-+eE_ \t\r\x0b\x0c\xa0\u2007١٢nainfNIF,;\n"x')
    return "".join(rng.choice(alphabet, size=int(rng.integers(0, 9))).tolist())


def _csv_variant(rng, data: bytes, kind: str) -> tuple[bytes, bool]:
    """A damaged CSV and whether the damage may leave other valid numbers in cells."""
    if kind == "truncate":
        return data[: int(rng.integers(0, len(data) + 1))], False
    if kind == "flip":
        return damage.flipped(data, int(rng.integers(len(data))), int(rng.integers(8))), True
    lines = data.decode().split("\n")
    i, j = (int(x) for x in rng.integers(0, len(lines), 2))
    if kind == "cell":
        cells = lines[i].split(";")
        cells[j % len(cells)] = _cell(rng)
        lines[i] = ";".join(cells)
        return "\n".join(lines).encode(), True
    if rng.random() < 0.5:
        lines[i], lines[j] = lines[j], lines[i]
    else:
        lines.insert(j, lines[i])
    return "\n".join(lines).encode(), False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=1000, help="per format and damage")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--identify", type=int, default=0, help="damaged CSV runs through identify")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix="forcetune-damage-"))
    rows = []
    violations: list[str] = []

    def tally(name, kind, run):
        counts: collections.Counter = collections.Counter()
        t = time.perf_counter()
        for k in range(args.variants):
            try:
                counts[run(k)] += 1
            except AssertionError as exc:
                counts["VIOLATION"] += 1
                if len(violations) < 20:
                    violations.append(f"{name} {kind} #{k}: {exc}")
        rows.append((name, kind, counts, time.perf_counter() - t))
        print(f"  {name} {kind}: done", file=sys.stderr)

    log, blob = damage.native_file(tmp)
    for kind in ("truncate", "flip"):

        def run(_, kind=kind):
            data = (
                blob[: int(rng.integers(0, len(blob) + 1))]
                if kind == "truncate"
                else damage.flipped(blob, int(rng.integers(len(blob))), int(rng.integers(8)))
            )
            p = damage.write(tmp, "n.mcap", data)
            return damage.check_native(log, damage.read_or_error(read_log, p))

        tally("native", kind, run)

    import tomllib

    cmap = parse_channel_map(tomllib.loads(fs.CHANNEL_MAP), "map.toml")
    rig, blobs, intact = damage.foreign_files(tmp)
    for enc, data0 in blobs.items():
        for kind in ("truncate", "flip"):

            def run(_, kind=kind, data0=data0, enc=enc):
                data = (
                    data0[: int(rng.integers(0, len(data0) + 1))]
                    if kind == "truncate"
                    else damage.flipped(data0, int(rng.integers(len(data0))), int(rng.integers(8)))
                )
                p = damage.write(tmp, f"{enc}.mcap", data)
                return damage.check_foreign(rig, intact, damage.read_or_error(open_log, p, cmap))

            tally(enc, kind, run)

    csv_map = load_channel_map(DATA / "rig-controller-map.toml")
    columns = {k: (s.column, s.scale, s.offset) for k, s in csv_map.signals.items()}
    csv0 = (DATA / "rig-controller.csv").read_bytes()
    csv_intact = {t: r[0] for t, r in damage.CsvOracle(csv0, ";", "time_s").rows.items()}
    for kind in ("truncate", "flip", "cell", "dup/swap"):

        def run(_, kind=kind):
            data, may_change = _csv_variant(rng, csv0, kind)
            back = damage.read_or_error(open_log, damage.write(tmp, "d.csv", data), csv_map)
            oracle = damage.CsvOracle(data, ";", "time_s")
            return damage.check_csv(back, csv_intact, oracle, columns, text_may_change=may_change)

        tally("csv", kind, run)

    if args.identify:
        _identify(args, rng, tmp, rows, violations)

    print(
        f"\n{'format':10} {'damage':9} {'variants':>8} "
        + " ".join(f"{o:>10}" for o in OUTCOMES)
        + f" {'VIOLATION':>10} {'time_s':>7}"
    )
    for name, kind, counts, dt in rows:
        total = sum(counts.values())
        print(
            f"{name:10} {kind:9} {total:8d} "
            + " ".join(f"{counts[o]:10d}" for o in OUTCOMES)
            + f" {counts['VIOLATION']:10d} {dt:7.1f}"
        )
    for v in violations:
        print("VIOLATION:", v)
    sys.exit(1 if violations else 0)


def _identify(args, rng, tmp, rows, violations) -> None:
    """``identify`` on damaged CSV exports of a synthetic run (the tests' fixture)."""
    from synthetic import PaperRig, excitation, synthetic_log

    from forcetune.pipeline.identify import identify

    ms = excitation(period_s=2.0, periods=3, transient_periods=1)
    log = synthetic_log(PaperRig(zeta_st=0.17), ms, 5)
    fs_hz, _, v = log.aligned(["x_cmd", "x_p", "x_st", "f"])
    data0 = (
        "time_s;x_cmd;x_p;x_st;f\n"
        + "".join(
            f"{i / fs_hz!r};{a!r};{b!r};{c!r};{e!r}\n"
            for i, (a, b, c, e) in enumerate(v.T.tolist())
        )
    ).encode()
    (tmp / "map.toml").write_text(
        'format = "forcetune.channel_map/1"\n[time]\nsource = "time_s"\nunit = "s"\n'
        '[csv]\ndelimiter = ";"\n'
        + "".join(f'[signals.{k}]\ncolumn = "{k}"\n' for k in ("x_cmd", "x_p", "x_st", "f"))
    )
    cmap = load_channel_map(tmp / "map.toml")
    ref = identify(
        [open_log(damage.write(tmp, "r.csv", data0), cmap)], excitation=ms, dynamic=False
    ).model

    intact = {t: r[0] for t, r in damage.CsvOracle(data0, ";", "time_s").rows.items()}
    columns = {k: (k, 1.0, 0.0) for k in ("x_cmd", "x_p", "x_st", "f")}
    counts: collections.Counter = collections.Counter()
    t = time.perf_counter()
    for k in range(args.identify):
        kind = ("flip", "cell", "dup/swap")[k % 3]
        data, may_change = _csv_variant(rng, data0, kind)
        back = damage.read_or_error(open_log, damage.write(tmp, "d.csv", data), cmap)
        oracle = damage.CsvOracle(data, ";", "time_s")
        try:
            out = damage.check_identify(
                back, ms, ref, intact, oracle, columns, text_may_change=may_change
            )
        except AssertionError as exc:
            out = "VIOLATION"
            violations.append(f"identify {kind} #{k}: {exc}")
        counts["exact" if out == "model" else out] += 1
    rows.append(("identify", "csv mix", counts, time.perf_counter() - t))


if __name__ == "__main__":
    main()
