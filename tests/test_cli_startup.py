"""The command line's start-up: what it imports, and what every command's help says.

The budget is in modules, not seconds (the machine is shared): ``--version``, ``--help``
and ``rigs`` must not load the numerical stack, and ``info`` of a log not the
identification, design, control or plotting code.  `benchmarks/startup_and_threads.py`
measures the CPU time.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import typer.main

from forcetune.cli.app import COMMANDS, app, leaf_commands
from forcetune.logs import Log, Signal, write_log

NUMERICAL = ("numpy", "scipy", "control", "matplotlib")
ANALYSIS = ("scipy.optimize", "scipy.stats", "control", "matplotlib", "forcetune.sysid",
            "forcetune.compensator", "forcetune.report", "forcetune.verify")  # fmt: skip

PROBE = """
import io, json, sys, contextlib
from forcetune.cli import main
argv = json.loads(sys.argv[1])
code = 0
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        main(argv)
    except SystemExit as exc:
        code = exc.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def _modules(argv: list[str]) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argv)], capture_output=True, text=True, check=True
    )
    d = json.loads(out.stdout)
    assert d["code"] == 0, argv
    return set(d["modules"])


def _loaded(modules: set[str], packages: tuple[str, ...]) -> list[str]:
    return sorted(p for p in packages if any(m == p or m.startswith(p + ".") for m in modules))


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["rigs"], ["rigs", "--json"]])
def test_listing_commands_do_not_load_the_numerical_stack(argv):
    modules = _modules(argv)
    assert _loaded(modules, (*NUMERICAL, "forcetune.logs")) == []


def test_info_of_a_small_log_loads_no_analysis(tmp_path):
    log = Log({"x_p": Signal("x_p", np.zeros(64), 1024.0, 0, "m")}, metadata={"mode": "position"})
    path = write_log(log, tmp_path / "small.mcap")
    assert _loaded(_modules(["info", str(path)]), ANALYSIS) == []
    assert _loaded(_modules(["info", str(path), "--json"]), ANALYSIS) == []


GROUP = typer.main.get_command(app)
LEAVES = {name: build for name, _, build in leaf_commands()}


#: Commands whose listed help is known to differ from their own (product bugs).
LISTED_HELP_BUGS: dict[str, str] = {}


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=LISTED_HELP_BUGS[n]))
        if n in LISTED_HELP_BUGS
        else n
        for n in LEAVES
    ],
)
def test_every_command_states_its_exit_status_and_its_listed_help_is_its_own(name):
    real = LEAVES[name]()
    assert "Exit status" in real.help, name
    group, _, sub = name.partition(" ")
    listed = GROUP.get_command(None, group)
    if sub:  # a group's command: the group lists it by its own help's first sentence
        assert listed.commands[sub].help == real.help
        real = listed
    assert " ".join(real.help.split("\n\n")[0].split()) == COMMANDS[group][1]
    assert "Exit status" in real.help


def test_root_help_states_exit_statuses_and_offers_completion(cli):
    r = cli("--help")
    assert r.code == 0 and "Exit status" in r.out and "--install-completion" in r.out
    assert all(name in r.out for name in COMMANDS)
