"""No command replaces one of its own inputs, whatever the option and however it is named.

Every command declares the parameters that name files it reads and writes
(:func:`forcetune.cli.common.file_roles`); the first test holds that declaration to the
command's actual parameters, so an option that can name a file cannot be added without
being declared.  The second builds, for every declared (input, output) pair of every
command, runs where the output names the input file -- the same path, a hard link, a
symbolic link to it, and the input given through a symbolic link -- including files the
command would write inside an output directory or next to an output stem, and requires
exit status 2, one line, and every file left as it was, even with ``--force``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import typing
from pathlib import Path

import numpy as np
import pytest
import typer.main

from forcetune.cli.app import app, leaf_commands
from forcetune.cli.common import FileRoles
from forcetune.compensator import c2_one
from forcetune.drive.file import drive_paths
from forcetune.excitation import SIGNAL_FORMATS, design_multisine
from forcetune.excitation.export import output_paths as excitation_paths
from forcetune.logs import write_log
from forcetune.pipeline.demo import output_paths as demo_paths
from forcetune.pipeline.drive import make_drive
from forcetune.pipeline.identify import identify
from forcetune.pipeline.iterate import RUN_LOG, SUMMARY
from forcetune.pipeline.report import pdf_path
from forcetune.pipeline.tune import default_outputs
from forcetune.pipeline.verify import RESULT_FILE
from forcetune.rig import load_rig
from forcetune.simulator import simulate
from forcetune.sysid.plot import PLOTS
from forcetune.verify.result import LOG_FILES

RIG = "paper-case2"

#: Parameters typed ``str`` that never name a file (a new ``str`` parameter must be
#: declared as an input or output, or listed here).
HISTORY_COLUMNS = {"kind", "time_column", "value_column", "time_unit", "value_unit", "baseline"}
NOT_FILES = {
    "drive": HISTORY_COLUMNS,
    "excite": {"grid", "shape", "kind", "phases", "formats"},
    "iterate": HISTORY_COLUMNS,
    "tune": {"form", "force_feedback", "delay_method", "inner_loop", "equalise", "objective",
             "scheduler"},
    "spring": {"force_feedback"},
    "simulate": {"mode", "fmt"},
    "verify": {"perturb_range", "scheduler"},
    "campaign add": {"kind", "time", "label", "name"},
    "campaign run": {"scheduler"},
    "campaign report": {"scheduler"},
    "campaign remove": {"runs"},
}

#: Commands whose output (a directory) is their first positional argument, before inputs.
OUTPUT_FIRST = {"campaign add"}

#: How each declared input is given: (option, or None for a positional; fixture file or,
#: for "drive", directory).
INPUTS = {
    "demo": {"rig": ("--rig", "rig")},
    "drive": {
        "history": (None, "history"),
        "model": ("--model", "model"),
        "rig": ("--rig", "rig"),
        "coeffs": ("--coeffs", "coeffs"),
    },
    "excite": {"amplitudes": ("--amplitudes", "amplitudes"), "rig": ("--rig", "rig")},
    "export": {"log": (None, "log"), "channel_map": ("--map", "map")},
    "identify": {
        "logs": (None, "log"),
        "excitation": ("--excitation", "excitation"),
        "channel_map": ("--map", "map"),
        "rig": ("--rig", "rig"),
    },
    "info": {"log": (None, "log"), "channel_map": ("--map", "map")},
    "iterate": {
        "source": (None, "drive"),
        "log": (None, "log"),
        "channel_map": ("--map", "map"),
        "rig": ("--rig", "rig"),
        "model": ("--model", "model"),
        "coeffs": ("--coeffs", "coeffs"),
    },
    "report": {
        "logs": (None, "log"),
        "model": ("--model", "model"),
        "coeffs": ("--coeffs", "coeffs"),
        "verify": ("--verify", "verify"),
        "channel_map": ("--map", "map"),
    },
    "rigs": {"show": ("--show", "rig")},
    "simulate": {
        "rig": ("--rig", "rig"),
        "excitation": ("--excitation", "excitation"),
        "coeffs": ("--coeffs", "coeffs"),
    },
    "spring": {
        "model": (None, "model"),
        "excitation": ("--excitation", "excitation"),
        "rig": ("--rig", "rig"),
    },
    "tune": {
        "model": (None, "model"),
        "excitation": ("--excitation", "excitation"),
        "rig": ("--rig", "rig"),
    },
    "verify": {
        "coeffs": (None, "coeffs"),
        "rig": ("--rig", "rig"),
        "history": ("--history", "history"),
        "model": ("--model", "model"),
    },
    "campaign add": {
        "logs": (None, "log"),
        "channel_map": ("--map", "map"),
        "excitation": ("--excitation", "excitation"),
        "coeffs": ("--coeffs", "coeffs"),
    },
    "campaign status": {"directory": (None, "campaign")},
}


#: Inputs that only matter when ``iterate`` runs on the simulator (``--rig``).
ON_THE_SIMULATOR = {"rig", "model", "coeffs"}


def _mode(command: str, read: str) -> str:
    """``iterate`` corrects a logged run, or runs on the simulator for these inputs."""
    return "simulator" if command == "iterate" and read in ON_THE_SIMULATOR else ""


#: Arguments a mode always needs besides the required ones: (inputs, extra options).
ALWAYS = {("iterate", ""): ({"log"}, []), ("iterate", "simulator"): ({"rig"}, ["--runs", "1"])}


def _outputs(
    command: str, param: str, where: Path, mode: str = ""
) -> list[tuple[list, list, Path]]:
    """For an output parameter: (positional arguments, options, a file the command writes).

    Directories and stems list every file the command writes there (from the pipeline's
    own names), so an input found inside an output directory is covered too.
    """
    f = where / "out.dat"
    d = where / "outdir"
    formats = [a for x in SIGNAL_FORMATS for a in ("--format", x)]
    iterated = [d / SUMMARY, d / "iteration-0" / RUN_LOG, *drive_paths(d / "iteration-1").values()]
    return {
        ("drive", "out"): [([], ["--out", d], p) for p in drive_paths(d).values()],
        ("iterate", "out"): [
            ([], ["--out", d], p)
            for p in (iterated if mode == "simulator" else drive_paths(d).values())
        ],
        ("tune", "matlab"): [([], ["--mat", f], f)],
        ("demo", "out"): [
            ([], ["--out", d], p)
            for p in [*demo_paths(d).values(), *(d / "verify" / n for n in LOG_FILES.values())]
        ],
        ("excite", "out"): [
            ([], ["--out", d / "stem", "--plot", *formats], p)
            for p in excitation_paths(d / "stem", SIGNAL_FORMATS, plot=True).values()
        ],
        ("identify", "out"): [([], ["--out", f], f)],
        ("identify", "plot"): [([], ["--plot", d], d / f"{n}.png") for n in PLOTS],
        ("info", "map_file"): [([f], ["--suggest-map"], f)],
        ("report", "out"): [([], ["--out", f], f), ([], ["--out", f, "--pdf"], pdf_path(f))],
        ("simulate", "out"): [([], ["--out", f], f)],
        ("export", "out"): [([], ["--out", f], f)],
        ("spring", "out"): [([], ["--out", f], f)],
        ("spring", "plot"): [([], ["--plot", f], f)],
        ("tune", "out"): [([], ["--out", f], p) for p in default_outputs(f)],
        ("tune", "baseline_out"): [([], ["--baseline-out", f], f)],
        ("tune", "header"): [([], ["--header", f], f)],
        ("verify", "out"): [([], ["--out", d], d / n) for n in [RESULT_FILE, *LOG_FILES.values()]],
        ("campaign add", "directory"): [([d], [], d / n) for n in ("campaign.toml", "runs.json")],
        ("campaign run", "directory"): [([d], [], d / "results.csv")],
        ("campaign report", "directory"): [([d], [], d / "report.html")],
        ("campaign report", "out"): [([d], ["--out", f], f)],
        ("campaign remove", "directory"): [([d], [], d / "runs.json")],
    }[command, param]


#: The click group of the command line, built once (``forcetune.cli.main`` builds it on
#: every call, which is most of the cost of a refused run).
GROUP = typer.main.get_command(app)


def _commands():
    """Every command (a group's as ``"campaign add"``), its function and its parameters."""
    for name, callback, _ in leaf_commands():
        group, _, sub = name.partition(" ")
        command = GROUP.commands[group]
        yield name, callback, (command.commands[sub] if sub else command).params


def _run(capsys, argv: list) -> tuple[int, str]:
    """Exit status and stderr of the command line on ``argv`` (as ``forcetune.cli.main``)."""
    capsys.readouterr()
    rv = GROUP.main(args=[str(a) for a in argv], prog_name="forcetune", standalone_mode=False)
    return (rv if isinstance(rv, int) else 0), capsys.readouterr().err


def _names_files(annotation) -> str:
    """'path', 'str' or '' for a parameter's annotation."""
    args = typing.get_args(annotation)
    if annotation is Path or Path in args:
        return "path"
    if annotation is str or str in args:
        return "str"
    return ""


def test_every_parameter_that_can_name_a_file_is_declared():
    seen = set()
    for name, callback, params in _commands():
        roles = getattr(callback, "file_roles", None)
        assert roles is not None, f"{name}: declare its files with @file_roles"
        seen.add(name)
        declared = set(roles.reads) | set(roles.writes)
        for p in params:
            kind = _names_files(p.type_descriptor.annotation)
            if not kind or p.name in declared:
                continue
            assert kind == "str" and p.name in NOT_FILES.get(name, ()), (
                f"{name} {p.opts[0]}: declare it in @file_roles(reads=..., writes=...)"
            )
        assert set(INPUTS.get(name, {})) == set(roles.reads), f"{name}: INPUTS is out of date"
        for out in roles.writes:
            assert _outputs(name, out, Path("x")), f"{name} {out}: no outputs listed"
    assert seen >= {"demo", "excite", "identify", "report", "simulate", "tune", "verify"}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One valid file of each kind a command reads (a short simulated test)."""
    d = tmp_path_factory.mktemp("inputs")
    rig = load_rig(RIG)
    ms = design_multisine(
        period_s=2.0, band_hz=(0.5, 20.0), periods=2, fade_s=1.0, phase_method="schroeder"
    )
    log = simulate(rig, ms, seed=0).log
    paths = {k: d / n for k, n in (
        ("excitation", "exc.json"), ("log", "run.mcap"), ("model", "model.json"),
        ("coeffs", "coeffs.json"), ("rig", "lab.toml"), ("map", "map.toml"),
        ("verify", "verify.json"), ("amplitudes", "amplitudes.txt"),
    )}  # fmt: skip
    paths["excitation"].write_text(ms.to_json())
    write_log(log, paths["log"])
    model = identify([log], dynamic=False).model
    model.save(paths["model"])
    c2_one(model.compliance.k_lc, 1024.0).save(paths["coeffs"])
    paths["rig"].write_text(rig.to_toml())
    paths["map"].write_text(
        'format = "forcetune.channel_map/1"\n[time]\nsource = "log_time"\n'
        '[signals.x_p]\ntopic = "/rig/x_p"\nfield = "value"\n'
    )
    paths["verify"].write_text(json.dumps({"format": "forcetune.verify/1"}))
    paths["amplitudes"].write_text("".join(f"{f / 8:g}, 1e-3\n" for f in range(4, 161)))
    t = np.arange(4096) / 1024.0
    paths["history"] = d / "history.csv"
    paths["history"].write_text(
        "time_s,f_des_N\n" + "".join(f"{a:.6f},{50 * np.sin(6 * a):.6f}\n" for a in t)
    )
    paths["drive"] = make_drive(
        paths["history"], d / "drive", model=paths["model"], rig=RIG
    ).directory
    return paths


def _snapshot(root: Path) -> dict[str, tuple[str, str]]:
    """Every entry under ``root``: links by target, files by SHA-256."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = ("link", os.readlink(p))
            elif p.is_file():
                out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
            else:
                out[rel] = ("dir", "")
    return out


def _place(variant: str, source: Path, written: Path, where: Path) -> Path:
    """Make ``written`` (a file the command writes) the input; return the input's name.

    An input directory (a drive) is placed as the directory holding ``written``, with
    ``written`` among its files.
    """
    written.parent.mkdir(parents=True, exist_ok=True)
    if source.is_dir():
        inside = where / "in" / "input-dir"
        target = written.parent if variant in ("same", "input-via-symlink") else inside
        shutil.copytree(source, target, dirs_exist_ok=True)
        if variant == "same":
            return target
        if variant == "input-via-symlink":
            (where / "in").mkdir(exist_ok=True)
            (where / "in" / "link").symlink_to(target)
            return where / "in" / "link"
        if variant == "hard-link":
            os.link(inside / written.name, written)
        else:
            written.symlink_to(inside / written.name)
        return inside
    content = source.read_bytes()
    elsewhere = where / "in" / written.name
    if variant == "same":
        written.write_bytes(content)
        return written
    if variant == "input-via-symlink":
        written.write_bytes(content)
        elsewhere.parent.mkdir(exist_ok=True)
        elsewhere.symlink_to(written)
        return elsewhere
    elsewhere.parent.mkdir(exist_ok=True)
    elsewhere.write_bytes(content)
    if variant == "hard-link":
        os.link(elsewhere, written)
    else:
        written.symlink_to(elsewhere)
    return elsewhere


PAIRS = [
    (name, read, write)
    for name, callback, _ in _commands()
    for read in getattr(callback, "file_roles", FileRoles()).reads
    for write in getattr(callback, "file_roles", FileRoles()).writes
]
VARIANTS = ("same", "hard-link", "output-is-symlink", "input-via-symlink")


@pytest.mark.parametrize(("command", "read", "write"), PAIRS)
def test_no_output_replaces_an_input(capsys, files, tmp_path, command, read, write):
    params = {p.name: p for name, _, ps in _commands() if name == command for p in ps}
    source = files[INPUTS[command][read][1]]
    mode = _mode(command, read)
    always, extra = ALWAYS.get((command, mode), (set(), []))
    for i in range(len(_outputs(command, write, tmp_path, mode))):
        # Links for the first file an option writes; every file it writes named directly.
        for variant in VARIANTS if i == 0 else VARIANTS[:1]:
            where = tmp_path / f"{i}-{variant}"
            out_positional, out_options, written = _outputs(command, write, where, mode)[i]
            name = _place(variant, source, written, where)
            positional, options = [], []
            for other, (opt, k) in INPUTS[command].items():
                if other == read or params[other].required or other in always:
                    value = name if other == read else files[k]
                    positional += [value] if opt is None else []
                    options += [] if opt is None else [opt, value]
            ins, outs = (out_positional, positional) if command in OUTPUT_FIRST else (positional, out_positional)
            argv = [*command.split(), *ins, *outs, *options, *extra, *out_options]
            if "force" in params:
                argv.append("--force")
            before = _snapshot(where)
            code, err = _run(capsys, argv)
            what = f"{' '.join(map(str, argv))} ({variant})"
            assert code == 2, f"{what}: exit {code}\n{err}"
            assert len(err.strip().splitlines()) == 1, f"{what}: {err}"
            assert "is an input of this command" in err, f"{what}: {err}"
            assert _snapshot(where) == before, f"{what}: files changed"


def test_inputs_named_inside_a_verify_file_are_not_replaced(cli, files, tmp_path):
    """report reads the force logs a verify file names: they are its inputs too."""
    v = tmp_path / "v"
    v.mkdir()
    log = v / LOG_FILES["compensated_multisine"]
    log.write_bytes(files["log"].read_bytes())
    result = dict.fromkeys(
        (
            "magnitude_min",
            "magnitude_max",
            "phase_error_max_deg",
            "nrms_error",
            "peak_error",
            "delay_ms",
        ),
        1.0,
    )
    record = {
        "format": "forcetune.verify/1",
        "pass": True,
        "band_hz": [0.5, 20.0],
        "spec": {"magnitude_tolerance": 0.02, "phase_tolerance_deg": 3.0},
        "logs": {"compensated_multisine": log.name},
        **result,
    }
    (v / RESULT_FILE).write_text(json.dumps(record))
    before = _snapshot(tmp_path)
    for out in (log, tmp_path / "link.mcap"):
        if out != log:
            os.link(log, out)
            before = _snapshot(tmp_path)
        r = cli("report", files["log"], "--verify", v / RESULT_FILE, "--out", out, "--force")
        assert r.code == 2 and "is an input of this command" in r.err, r.err
        assert _snapshot(tmp_path) == before
