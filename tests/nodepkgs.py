"""npm packages for tests that cross-check forcetune with JavaScript tools.

The packages are installed by the tests themselves, pinned, into a git-ignored folder
under ``tests/.node/``, so CI on a fresh machine runs them; a test is skipped, with the
reason, only when node or npm is not installed.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest


def installed(node_dir: Path, packages: dict[str, str]) -> bool:
    """Every package is in ``node_dir/node_modules`` at its pinned version."""
    for name, version in packages.items():
        meta = node_dir / "node_modules" / name / "package.json"
        if not meta.is_file() or json.loads(meta.read_text())["version"] != version:
            return False
    return True


def ensure_packages(node_dir: Path, packages: dict[str, str], what: str) -> str:
    """Install the pinned ``packages`` into ``node_dir`` if needed; return node's path.

    Skips the calling test when node or npm is missing (``what`` says what is not run).
    """
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip(f"node/npm not installed (node: {node}, npm: {npm}); {what} not run")
    if not installed(node_dir, packages):
        node_dir.mkdir(parents=True, exist_ok=True)
        proc = subprocess.run(
            [npm, "install", "--prefix", str(node_dir), "--no-audit", "--no-fund",
             "--loglevel=error", *(f"{n}@{v}" for n, v in packages.items())],
            capture_output=True,
            text=True,
            timeout=600,
        )  # fmt: skip
        assert proc.returncode == 0, f"npm install failed:\n{proc.stdout}\n{proc.stderr}"
        assert installed(node_dir, packages)
    return node


def run_json(node: str, script: Path, *args: str, timeout: float = 120) -> dict:
    """Run a node script and parse the JSON it prints (the test fails on a non-zero exit)."""
    proc = subprocess.run(
        [node, str(script), *map(str, args)], capture_output=True, text=True, timeout=timeout
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)
