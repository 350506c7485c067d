"""forcetune.parallel: the same results on every backend, failures kept to their items,
progress counted, bad executors refused in one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import parallelwork
import pytest

from forcetune.errors import InputError
from forcetune.parallel import ExecutorOptions, check_reachable, run_map
from forcetune.progress import Counts

ITEMS = [(seed, 24) for seed in range(6)]


def test_backends_give_the_same_results_bit_for_bit(dask_scheduler):
    cluster = dask_scheduler
    serial = run_map(parallelwork.seeded, ITEMS, executor=ExecutorOptions(backend="serial"))
    local = run_map(parallelwork.seeded, ITEMS, executor=ExecutorOptions(workers=2))
    dask = run_map(parallelwork.seeded, ITEMS, executor=ExecutorOptions.choose(scheduler=cluster))
    assert serial.values() == local.values() == dask.values()
    assert all(o.ok for o in serial.outcomes)
    assert local.executor == "2 local worker processes"
    assert dask.executor == f"Dask cluster at {cluster}"
    # The values are each item's own, in the items' order.
    assert serial.values()[2] == parallelwork.seeded(ITEMS[2])


@pytest.mark.parametrize("backend", ["serial", "local"])
def test_a_failing_item_gives_its_reason_and_the_others_their_results(backend):
    items = [1, 2, 3, 4, 6] + ([5, 7] if backend == "local" else [])
    events = []
    result = run_map(
        parallelwork.picky,
        items,
        executor=ExecutorOptions(backend=backend),
        progress=lambda step, event: events.append((step, event)),
        step="squares",
    )
    by_item = dict(zip(items, result.outcomes, strict=True))
    assert by_item[3].error == "item 3 is bad input second line"  # one line
    assert by_item[4].error == "ZeroDivisionError: item 4 divides by zero"
    for i in (1, 2, 6, 7):
        if i in by_item:
            assert by_item[i].ok and by_item[i].value == i * i
    if backend == "local":
        # The item that kills its worker is found (run alone, it kills it again); the items
        # that shared the broken pool are run again and give their results.
        assert by_item[5].error == "its worker process died (killed, or out of memory)"
    # Progress: started, counted after every item (failures included), done.
    assert events[0] == ("squares", "start") and events[-1] == ("squares", "done")
    counts = [Counts.parse(e) for _, e in events[1:-1]]
    assert counts[0] == Counts(0, len(items), 0)
    assert counts[-1] == Counts(len(items), len(items), len(result.failures))
    assert [c.done for c in counts] == list(range(len(items) + 1))


def test_bad_executors_are_refused_in_one_line():
    for kw, message in (
        ({"serial": True, "scheduler": "tcp://x:1"}, "--serial and --scheduler exclude"),
        ({"workers": 0}, "--workers must be a whole number"),
        ({"scheduler": "tcp://x:1", "workers": 2}, "a Dask cluster has its own workers"),
        ({"scheduler": " "}, "--scheduler needs an address"),
    ):
        with pytest.raises(InputError, match=message):
            ExecutorOptions.choose(**kw)


def test_an_unreachable_scheduler_is_one_line_before_any_item_runs():
    ex = ExecutorOptions(backend="dask", scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)
    with pytest.raises(
        InputError, match=r"cannot reach the Dask scheduler at tcp://127\.0\.0\.1:9"
    ) as e:
        check_reachable(ex)
    assert "\n" not in str(e.value)
    ran = []
    with pytest.raises(InputError):
        run_map(parallelwork.seeded, ITEMS, executor=ex, progress=lambda s, e: ran.append(e))
    assert ran == []  # refused before the progress even started


def test_the_local_path_needs_no_dask(tmp_path):
    """Without dask installed (its import blocked) the local pool works and --scheduler
    names the extra to install."""
    script = tmp_path / "nodask.py"
    script.write_text(
        "import sys, json\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('dask', 'distributed'):\n"
        "            raise ImportError(f'blocked {name}')\n"
        "sys.meta_path.insert(0, Block())\n"
        "from forcetune.errors import InputError\n"
        "from forcetune.parallel import ExecutorOptions, run_map\n"
        "import parallelwork\n"
        "if __name__ == '__main__':\n"
        "    r = run_map(parallelwork.seeded, [(1, 8), (2, 8)], executor=ExecutorOptions(workers=2))\n"
        "    try:\n"
        "        run_map(parallelwork.seeded, [(1, 8)], executor=ExecutorOptions.choose(scheduler='tcp://127.0.0.1:9'))\n"
        "        refused = None\n"
        "    except InputError as exc:\n"
        "        refused = str(exc)\n"
        "    print(json.dumps({'ok': [o.ok for o in r.outcomes], 'refused': refused,\n"
        "                      'dask': 'distributed' in sys.modules}))\n"
    )
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["ok"] == [True, True] and not d["dask"]
    assert "pip install 'forcetune[cluster]'" in d["refused"]
