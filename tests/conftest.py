"""Shared test helpers."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

from forcetune.cli import main

#: The small excitation of :func:`small_run`: a 1 s multisine of 2 periods (a 4 s log).
SHORT_EXCITATION = dict(
    period_s=1.0, band_hz=(1.0, 20.0), periods=2, phase_method="schroeder", fade_s=0.5
)


@dataclass
class CliResult:
    code: int
    out: str
    err: str

    def json(self):
        return json.loads(self.out)


@pytest.fixture
def cli(capsys):
    """Run the command line in-process: ``cli("excite", "--json", ...)``."""

    def run(*args: str) -> CliResult:
        capsys.readouterr()
        code = 0
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run


@pytest.fixture(scope="session")
def small_run(tmp_path_factory):
    """A small excitation (``exc.json``, :data:`SHORT_EXCITATION`), its simulated log on
    paper-case1 (``run.mcap``), C2 = 1 coefficients (``c2.json``) and the model identified
    from the log (``model.json``), in one directory that the tests only read."""
    from forcetune.compensator import c2_one
    from forcetune.excitation import design_multisine, write_excitation
    from forcetune.pipeline.identify import identify
    from forcetune.pipeline.simulate import simulate_to_log

    d = tmp_path_factory.mktemp("small-run")
    write_excitation(design_multisine(**SHORT_EXCITATION), d / "exc", formats=())
    run = simulate_to_log(d / "run.mcap", rig="paper-case1", excitation=d / "exc.json")
    c2_one(19440.0, 1024.0).save(d / "c2.json")
    identify([run.path], out=d / "model.json")
    return d


@pytest.fixture(scope="session")
def small_campaign(tmp_path_factory):
    """The tests' synthetic campaign (tests/campaignsynth.py, ``SMALL``), built and
    registered once; a test that changes it works on a copy."""
    from campaignsynth import SMALL, build_campaign

    from forcetune.parallel import ExecutorOptions

    root = tmp_path_factory.mktemp("campaign")
    return build_campaign(
        SMALL, root / "campaign", root / "logs", executor=ExecutorOptions(backend="serial")
    )


@pytest.fixture(scope="session")
def dask_scheduler():
    """The scheduler address of a LocalCluster of 2 worker processes (one for the session)."""
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster.scheduler_address
