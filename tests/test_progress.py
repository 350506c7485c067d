"""Progress: the stages report their steps; the display shows them on a terminal only."""

from __future__ import annotations

import sys

from forcetune.cli.progress import progress_display
from forcetune.pipeline import excite, identify, simulate, tune
from forcetune.progress import Steps


class Recorder:
    def __init__(self):
        self.events = []

    def __call__(self, step, event):
        self.events.append((step, event))

    def steps(self):
        """Each step once, started then done, in order."""
        assert self.events[::2] == [(s, "start") for s, _ in self.events[::2]]
        assert self.events[1::2] == [(s, "done") for s, _ in self.events[::2]]
        return [s for s, _ in self.events[::2]]


def test_steps_end_the_last_step_when_the_next_begins():
    rec = Recorder()
    steps = Steps(rec)
    steps("read")
    steps("fit")
    steps.done()
    steps.done()
    assert rec.events == [("read", "start"), ("read", "done"), ("fit", "start"), ("fit", "done")]
    Steps(None)("read")  # no callback, no report


def test_the_chain_reports_its_steps(tmp_path):
    rec = [Recorder() for _ in range(4)]
    stem = tmp_path / "exc"
    ex = excite.excite(stem, rig="paper-case1", formats=("csv",), period_s=2.0, periods=2,
                       transient_periods=1, starts=2, progress=rec[0])  # fmt: skip
    assert rec[0].steps() == list(excite.STEPS)
    run = simulate.simulate_to_log(tmp_path / "run.mcap", rig="paper-case1",
                                   excitation=ex.excitation, progress=rec[1])  # fmt: skip
    assert rec[1].steps() == list(simulate.STEPS)
    identify.identify([run.path], dynamic=False, out=tmp_path / "m.json", progress=rec[2])
    assert rec[2].steps() == list(identify.STEPS)
    # Today's predictive form, written whatever its checks say (a coarse model of case 1).
    tune.tune(tmp_path / "m.json", tmp_path / "c.json", rig="paper-case1", force=True,
              options=tune.TuneOptions(form="predictive", mc_draws=0), progress=rec[3])  # fmt: skip
    assert rec[3].steps() == list(tune.STEPS)


def test_display_only_on_a_terminal_and_never_with_json(capsys, monkeypatch):
    steps = {"read": "read the logs", "fit": "fit the models"}
    with progress_display(steps, json_out=False) as update:
        assert update is None  # pytest's stderr is not a terminal
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    with progress_display(steps, json_out=True) as update:
        assert update is None
    with progress_display(steps, json_out=False) as update:
        update("read", "start")
        update("read", "done")
    err = capsys.readouterr().err
    assert "read: read the logs" in err and "done" in err and "fit" not in err
