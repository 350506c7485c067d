"""Every number option of every command: the strict grammar, finite, in its physical range
(issue 23 item 4: ``tune --fs nan`` designed at 1024 Hz, ``--predictor-corner inf`` was
taken).  The options are found from the commands' signatures, so a new float option that
is not declared with :func:`forcetune.cli.strict.number_option` fails here.
"""

from __future__ import annotations

import inspect

import pytest

from forcetune import ranges
from forcetune.cli.app import leaf_commands
from forcetune.cli.strict import in_ranges, number, number_option

#: Placeholders for what a command needs before its options are converted.
REQUIRED = {
    "drive": ("h.csv",),
    "hybrid": ("three-storey-frame", "--model", "m.json"),
    "identify": ("x.mcap",),
    "iterate": ("d",),
    "tune": ("m.json",),
    "verify": ("c.json", "--rig", "paper-case1"),
    "campaign run": ("campaign-dir",),
    "campaign report": ("campaign-dir",),
}


def float_options():
    """(command, option flag, number of values, the option's info) of every option
    annotated with float (or a tuple holding floats)."""
    out = []
    for name, function, _ in leaf_commands():
        for p in inspect.signature(function).parameters.values():
            if "float" in str(p.annotation):
                info = p.default
                n = str(p.annotation).count("float") + str(p.annotation).count("int")
                out.append((name, info.param_decls[0], n if "tuple" in str(p.annotation) else 1,
                            info))  # fmt: skip
    return out


OPTIONS = float_options()
IDS = [f"{c}{o}" for c, o, _, _ in OPTIONS]


def test_the_options_are_found():
    assert len(OPTIONS) >= 50
    assert ("tune", "--fs") in {(c, o) for c, o, _, _ in OPTIONS}


@pytest.mark.parametrize("command, option, n, info", OPTIONS, ids=IDS)
def test_every_float_option_states_and_checks_its_range(command, option, n, info):
    assert info.callback is not None and info.callback.__qualname__.startswith(in_ranges.__name__)
    assert "Range: " in info.help, info.help
    # the strict grammar reads its text (ORDER HZ mixes an int: click converts, the range
    # callback refuses what is not finite)
    assert info.parser is number or option == "--rolloff", option


def _run(cli, command, option, values):
    return cli(*command.split(), *REQUIRED.get(command, ()), option, *values)


#: One option of each command that has any, and the mixed tuple, run through the
#: command line (every option's parser and range are checked above).
ON_THE_COMMAND_LINE = [
    o for o in OPTIONS
    if o[1] == "--rolloff" or o is next(x for x in OPTIONS if x[0] == o[0])
]  # fmt: skip


@pytest.mark.parametrize(
    "command, option, n, info", ON_THE_COMMAND_LINE, ids=[f"{c}{o}" for c, o, _, _ in ON_THE_COMMAND_LINE]
)
def test_a_value_that_is_not_finite_is_a_usage_error(cli, command, option, n, info):
    values = ["nan"] * n
    if option == "--rolloff":
        values[0] = "4"  # ORDER HZ: the order is an int
    r = _run(cli, command, option, values)
    assert r.code == 2, (r.code, r.out, r.err)
    line = r.err.strip()
    assert "\n" not in line and "Traceback" not in line
    assert f"Invalid value for '{option}'" in line, line
    assert "is not a number" in line or "must be a" in line, line


@pytest.mark.parametrize("command, option, n, info", OPTIONS, ids=IDS)
def test_a_value_beyond_the_range_is_refused_by_the_option(command, option, n, info):
    import typer

    for bad in (float("inf"), 1e30, -1e30):
        with pytest.raises(typer.BadParameter, match="must be a"):
            info.callback(bad if n == 1 else (4,) + (bad,) * (n - 1))


def test_the_message_states_the_range(cli):
    r = cli("tune", "m.json", "--fs", "1e9")
    assert "'--fs': 1000000000.0: must be a sample rate from 1 to 100000 Hz" in r.err
    r = cli("excite", "--band", "0", "20")
    assert "'--band': 0.0: must be a frequency above 0 and up to 100000 Hz" in r.err


def test_a_tuple_option_checks_each_value_against_its_own_range():
    check = in_ranges(ranges.FRACTION, ranges.PHASE)
    assert check((0.05, 7.5)) == (0.05, 7.5)
    for bad in ((2.0, 7.5), (0.05, 200.0)):
        with pytest.raises(Exception, match="must be a"):
            check(bad)
    opt = number_option(None, "--x", within=ranges.MASS, help="A mass, kg.")
    assert opt.help == "A mass, kg. Range: mass from 0.001 to 1e+07 kg."


def test_every_range_is_finite_and_ordered():
    for name, rng in ranges.RANGES.items():
        assert rng.lo < rng.hi and all(map(lambda v: v == v and abs(v) < float("inf"), (rng.lo, rng.hi))), name
        assert rng.contains(rng.hi) and not rng.contains(float("nan"))
        assert rng.contains(rng.lo) != rng.lo_open
