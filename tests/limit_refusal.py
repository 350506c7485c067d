"""Helpers of the limit-refusal tests (issue 23 item 2): a bundled rig's file with some
limits changed, and the checks every command's limit refusal must pass on the command
line (one line on stderr, one JSON document on stdout, the shared keys of
:class:`forcetune.rig.limits.LimitRefusal`)."""

from __future__ import annotations

import json
import re
from importlib.resources import files

import pytest


def rig_with_limits(directory, name: str = "paper-case1", **limits: float):
    """A copy of bundled rig ``name`` with ``[limits]`` keys changed, e.g.
    ``velocity_m_per_s=0.05``; returns its path."""
    text = (files("forcetune.rig") / "data" / f"{name}.toml").read_text()
    for key, value in limits.items():
        text, n = re.subn(rf"(?m)^{key} = [^#\n]*", f"{key} = {value!r} ", text)
        assert n == 1, key
    path = directory / f"{name}-limits.toml"
    path.write_text(text)
    return path


def only_limit_exceeded(result, quantity: str, exit_status: int, scaled: str) -> dict:
    """Check a refusal over exactly one limit, ``quantity``: the exit status, one line on
    stderr that names it (and no other limit) with its value, limit and margin and the
    largest scale that passes, and one JSON document whose keys say the same.

    Returns the document.
    """
    assert result.code == exit_status, result.err
    line = result.err.strip()
    assert len(line.splitlines()) == 1, result.err
    doc = json.loads(result.out)  # exactly one document
    assert doc["error"] == line and doc["exit_status"] == exit_status
    exceeded = doc["limits_exceeded"]
    assert exceeded and {e["quantity"] for e in exceeded} == {quantity}, exceeded
    for e in exceeded:
        assert e["value"] > e["limit"] > 0 and e["unit"]
        assert e["margin"] == pytest.approx(1 - e["value"] / e["limit"])
        assert f"margin {100 * e['margin']:+.1f} %" in line
    # the line names that limit and no other (the force is named in other words too:
    # "peak force", "force multisine")
    named = line.split("; scale ")[0]
    assert quantity in named
    for other in {"stroke", "velocity", "acceleration", "valve", "spool"} - {quantity}:
        assert not re.search(rf"\b{other}\b", named), (other, line)
    k = doc["scale_factor"]
    assert 0 < k < 1 and doc["scaled"] == scaled
    # rounded down to 4 significant figures, so that the figure as printed passes
    assert (1 - 1e-3) * k * doc["peak"] <= doc["largest_passing_peak"] <= k * doc["peak"]
    assert f"; scale {scaled} by at most {k:.4g} (" in line and ") to pass every limit" in line
    return doc
