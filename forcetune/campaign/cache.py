"""Per-run results of a campaign, cached by key, and the SHA-256 of its logs.

A run's key (:func:`forcetune.campaign.work.task_key`) is made from its log's SHA-256 and
the options that change its result; its record is ``cache/<key>.json``.  A re-run with
nothing new finds every key there and does no work.  A log's SHA-256 is computed once per
content: ``cache/hashes.json`` keeps it with the file's size, modification time, change
time and inode, and the file is read again only when one of those changed (or with
``rehash``).  Computing it is cheap (1.4 GB/s here, 0.46 s for 200 two-minute logs) but
reading hour-long logs back from disk is not.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from forcetune.campaign.directory import CampaignDirectory, file_sha256
from forcetune.fileio import write_text

HASHES_FILE = "hashes.json"


class RunCache:
    """The cache of one campaign directory.

    Parameters
    ----------
    directory : CampaignDirectory
    """

    def __init__(self, directory: CampaignDirectory) -> None:
        self.dir = directory.cache_dir
        self._hashes: dict[str, list] | None = None
        self._hashes_changed = False

    # -- records --------------------------------------------------------------------------
    def path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def load(self, key: str) -> dict[str, Any] | None:
        """The record cached under ``key`` (None if there is none, or it is unreadable)."""
        p = self.path(key)
        try:
            text = p.read_text("utf-8")
        except (FileNotFoundError, UnicodeDecodeError):
            return None
        try:
            d = json.loads(text)
        except ValueError:
            return None  # a damaged entry is redone, not trusted
        return d if isinstance(d, dict) and d.get("key") == key else None

    def store(self, key: str, record: dict[str, Any]) -> None:
        """Cache ``record`` under ``key`` (atomically; an entry of that key is replaced)."""
        from forcetune.fileio import jsonable

        text = json.dumps(jsonable({**record, "key": key}), separators=(",", ":"), allow_nan=False)
        write_text(self.path(key), text, force=True)

    # -- log hashes -----------------------------------------------------------------------
    def _memo(self) -> dict[str, list]:
        if self._hashes is None:
            try:
                d = json.loads((self.dir / HASHES_FILE).read_text("utf-8"))
                self._hashes = d if isinstance(d, dict) else {}
            except (FileNotFoundError, ValueError, UnicodeDecodeError):
                self._hashes = {}
        return self._hashes

    def sha256(self, path: Path, rehash: bool = False) -> str:
        """SHA-256 of a log's content (from the memo while the file is unchanged)."""
        st = os.stat(path)
        stamp = [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino]
        name = os.path.abspath(path)
        memo = self._memo()
        hit = memo.get(name)
        if not rehash and isinstance(hit, list) and len(hit) == 5 and hit[:4] == stamp:
            return str(hit[4])
        sha = file_sha256(path)
        memo[name] = [*stamp, sha]
        self._hashes_changed = True
        return sha

    def save_hashes(self) -> None:
        """Write the memo of log hashes if it changed."""
        if self._hashes_changed and self._hashes is not None:
            write_text(self.dir / HASHES_FILE, json.dumps(self._hashes, indent=0), force=True)
            self._hashes_changed = False
