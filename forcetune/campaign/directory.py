"""The campaign directory: plain files, no server.

::

    CAMPAIGN/
      campaign.toml        the settings (forcetune.campaign/1, :mod:`forcetune.campaign.config`)
      runs.json            the runs and compensators registered (forcetune.campaign_runs/1)
      compensators/        a copy of every coefficient file registered (c01-coeffs.json, ...)
      cache/               one result per run, named by its key (the log's SHA-256 and the
                           options that matter), and hashes.json (the SHA-256 of each log
                           by its size, modification time and inode)
      runs/<id>/           per-run files made from the results: model.json, report.html
      results.csv          the campaign table (results.parquet as well when pyarrow is there)
      drift.json           trends, flags and advice (forcetune.campaign_drift/1)
      report.html          the campaign report

Logs are not copied (they are large): the registry names them, relative to the campaign
directory when they are inside it (so a campaign moves with its logs), absolute
otherwise.  Channel maps and excitation files are named the same way; a compensator is
copied, so that the campaign keeps what was registered whatever becomes of the file.
Everything under the directory but ``campaign.toml`` is forcetune's own bookkeeping: the
campaign commands update it (atomically, under a lock: :meth:`CampaignDirectory.lock`),
and never write a file a run names.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import hashlib
import json
import os
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from forcetune.campaign.config import FILE as CONFIG_FILE
from forcetune.campaign.config import CampaignConfig, load_config
from forcetune.errors import InputError
from forcetune.fileio import read_json, write_bytes, write_text

RUNS_FILE = "runs.json"
RUNS_FORMAT = "forcetune.campaign_runs/1"

#: What a run is declared as: found from the log (``auto``), or stated.
KINDS = ("auto", "identification", "force")


def utc_text(ns: int) -> str:
    """``2026-03-02T08:00:00.000Z`` for a time in ns since the Unix epoch."""
    t = dt.datetime.fromtimestamp(ns // 1_000_000_000, dt.UTC)
    return t.strftime("%Y-%m-%dT%H:%M:%S") + f".{(ns % 1_000_000_000) // 1_000_000:03d}Z"


def parse_time(text: str, what: str = "--time") -> int:
    """ns since the Unix epoch of an ISO 8601 time (UTC unless it carries an offset).

    Raises
    ------
    InputError
        Not an ISO 8601 date and time.
    """
    try:
        t = dt.datetime.fromisoformat(str(text).strip())
    except ValueError:
        raise InputError(
            f"{what} {text!r} is not an ISO 8601 time (e.g. 2026-03-02T14:30:00Z)"
        ) from None
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    epoch = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
    delta = t - epoch
    return (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1_000


def now_text() -> str:
    """The current time, as :func:`utc_text` writes it."""
    return utc_text(time.time_ns())


@dataclass(frozen=True)
class RunEntry:
    """A registered run.

    Attributes
    ----------
    id : str
        ``r0001``, ... in the order of registration.
    log : str
        The log's path as stored (relative to the campaign directory, or absolute).
    map : str, optional
        Channel map of a foreign log (stored like ``log``).
    excitation : str, optional
        Excitation definition, for a log that carries none.
    kind : {"auto", "identification", "force"}
    time : str, optional
        The run's time as stated when it was added (UTC); otherwise it comes from the log.
    label : str
    added : str
        When it was registered (UTC).
    seq : int
        Registration order (1, 2, ...).
    """

    id: str
    log: str
    map: str | None = None
    excitation: str | None = None
    kind: str = "auto"
    time: str | None = None
    label: str = ""
    added: str = ""
    seq: int = 0


@dataclass(frozen=True)
class CompensatorEntry:
    """A registered compensator: in force from ``time``, else after the run ``after_seq``.

    Attributes
    ----------
    id : str
        ``c01``, ...
    file : str
        Its copy, relative to the campaign directory.
    sha256 : str
    source : str
        Where it was copied from.
    time : str, optional
        In force from this time (UTC) on.
    after_seq : int
        Without ``time``: in force for the runs registered after the first ``after_seq``.
    label : str
    added : str
    """

    id: str
    file: str
    sha256: str
    source: str = ""
    time: str | None = None
    after_seq: int = 0
    label: str = ""
    added: str = ""


@dataclass
class Registry:
    """``runs.json``: the runs and compensators of a campaign, in registration order."""

    runs: list[RunEntry] = field(default_factory=list)
    compensators: list[CompensatorEntry] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": RUNS_FORMAT,
            "runs": [asdict(r) for r in self.runs],
            "compensators": [asdict(c) for c in self.compensators],
        }

    @classmethod
    def from_dict(cls, d: Any, source: str) -> Registry:
        """Strict reading (one line naming what is wrong)."""
        if not isinstance(d, dict) or d.get("format") != RUNS_FORMAT:
            raise InputError(f"{source}: not a campaign registry ({RUNS_FORMAT})")

        def entries(key: str, kind: type) -> list:
            out = []
            for i, e in enumerate(d.get(key, [])):
                try:
                    out.append(kind(**e))
                except TypeError:
                    raise InputError(f"{source}: {key}[{i}] is not a valid entry") from None
            return out

        return cls(entries("runs", RunEntry), entries("compensators", CompensatorEntry))

    def next_seq(self) -> int:
        """Registration order of the next run (ids are never reused after a removal)."""
        return max((r.seq for r in self.runs), default=0) + 1

    def next_run_id(self) -> str:
        return f"r{self.next_seq():04d}"

    def next_compensator_id(self) -> str:
        n = max((int(c.id[1:]) for c in self.compensators if c.id[1:].isdigit()), default=0)
        return f"c{n + 1:02d}"

    def run(self, run_id: str) -> RunEntry:
        """The run of that id (InputError naming the ids there are otherwise)."""
        for r in self.runs:
            if r.id == run_id:
                return r
        raise InputError(f"no run {run_id!r} in this campaign ({len(self.runs)} runs)")


class CampaignDirectory:
    """Paths of a campaign directory, and its registry under a lock.

    Parameters
    ----------
    path : path-like
        The directory.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    # -- layout ---------------------------------------------------------------------------
    @property
    def config_file(self) -> Path:
        return self.path / CONFIG_FILE

    @property
    def runs_file(self) -> Path:
        return self.path / RUNS_FILE

    @property
    def cache_dir(self) -> Path:
        return self.path / "cache"

    @property
    def compensator_dir(self) -> Path:
        return self.path / "compensators"

    def run_dir(self, run_id: str) -> Path:
        return self.path / "runs" / run_id

    @property
    def results_csv(self) -> Path:
        return self.path / "results.csv"

    @property
    def results_parquet(self) -> Path:
        return self.path / "results.parquet"

    @property
    def drift_file(self) -> Path:
        return self.path / "drift.json"

    @property
    def report_file(self) -> Path:
        return self.path / "report.html"

    def resolve(self, stored: str) -> Path:
        """A path as the registry stores it, as a path to open."""
        p = Path(stored)
        return p if p.is_absolute() else self.path / p

    def stored(self, path: str | os.PathLike) -> str:
        """How the registry stores ``path``: relative inside the directory, else absolute."""
        p = Path(os.path.abspath(path))
        try:
            return str(p.relative_to(Path(os.path.abspath(self.path))))
        except ValueError:
            return str(p)

    # -- state ----------------------------------------------------------------------------
    @property
    def exists(self) -> bool:
        return self.config_file.is_file()

    def config(self) -> CampaignConfig:
        return load_config(self.path)

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the campaign's lock (one writer at a time: ``add`` and ``run`` wait)."""
        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.path / ".lock", "a") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def registry(self) -> Registry:
        """The registered runs and compensators (empty for a new campaign)."""
        if not self.runs_file.exists():
            return Registry()
        return Registry.from_dict(
            read_json(self.runs_file, "campaign registry"), str(self.runs_file)
        )

    def save_registry(self, registry: Registry) -> None:
        write_text(self.runs_file, json.dumps(registry.to_dict(), indent=1) + "\n", force=True)

    def create(self, config: CampaignConfig) -> None:
        """Write ``campaign.toml`` for a new campaign (never over an existing one)."""
        write_text(self.config_file, config.to_toml())


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            h.update(block)
    return h.hexdigest()


def register_compensator(
    directory: CampaignDirectory,
    registry: Registry,
    source: Path,
    time_ns: int | None,
    label: str,
) -> tuple[CompensatorEntry, bool]:
    """Copy a coefficient file into the campaign and register it; (entry, new).

    The file must be a valid coefficient file (:func:`forcetune.compensator.load_coefficients`).
    The same content registered again with the same time is not registered twice.
    """
    from forcetune.compensator import load_coefficients

    load_coefficients(source)  # refuses anything but a valid coefficient file
    data = source.read_bytes()
    sha = hashlib.sha256(data).hexdigest()
    time = None if time_ns is None else utc_text(time_ns)
    after = registry.next_seq() - 1
    for c in registry.compensators:
        if c.sha256 == sha and c.time == time and (time is not None or c.after_seq == after):
            return c, False
    cid = registry.next_compensator_id()
    name = f"{cid}-{source.name}"
    target = directory.compensator_dir / name
    write_bytes(target, data, force=True)
    entry = CompensatorEntry(
        cid, directory.stored(target), sha, str(source), time, after, label, now_text()
    )
    registry.compensators.append(entry)
    return entry, True


def register_run(
    directory: CampaignDirectory,
    registry: Registry,
    log: Path,
    *,
    channel_map: Path | None,
    excitation: Path | None,
    kind: str,
    time_ns: int | None,
    label: str,
) -> tuple[RunEntry, str]:
    """Register a log (or update the options of one registered before); (entry, what).

    ``what`` is ``added``, ``updated`` (its map, excitation, kind, time or label changed)
    or ``unchanged``.
    """
    if kind not in KINDS:
        raise InputError(f"unknown run kind {kind!r}; choose {', '.join(KINDS)}")
    stored = directory.stored(log)
    fields = {
        "map": None if channel_map is None else directory.stored(channel_map),
        "excitation": None if excitation is None else directory.stored(excitation),
        "kind": kind,
        "time": None if time_ns is None else utc_text(time_ns),
        "label": label,
    }
    for i, r in enumerate(registry.runs):
        if r.log == stored:
            new = replace(r, **fields)
            if new == r:
                return r, "unchanged"
            registry.runs[i] = new
            return new, "updated"
    entry = RunEntry(
        registry.next_run_id(), stored, added=now_text(), seq=registry.next_seq(), **fields
    )
    registry.runs.append(entry)
    return entry, "added"
