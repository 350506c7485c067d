"""The README's API section (examples/api_session.py) and the notebook example, run end
to end on arrays, and both the example and three misuses of the API through
``mypy --strict``."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import forcetune as ft

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "api_session.py"
NOTEBOOK = ROOT / "examples" / "api_notebook.ipynb"
MISUSE = ROOT / "tests" / "typing" / "api_misuse.py"
#: A short test: 2 measured periods (the data-quality warning), a short phase search, a
#: small Monte Carlo.
SHORT = {"periods": 2, "starts": 4, "mc_draws": 10}


#: The example's parameter line, and the short test's.
FULL = 'RIG, PERIODS, STARTS, MC_DRAWS = "peaking-loop", 4, 40, 40'
SHORT_LINE = 'RIG, PERIODS, STARTS, MC_DRAWS = "peaking-loop", {periods}, {starts}, {mc_draws}'


def _readme_snippet() -> str:
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Python API") :]
    start = section.index("```python\n") + len("```python\n")
    return section[start : section.index("```\n", start)]


def test_the_readme_snippet_is_the_example():
    """The README's snippet is examples/api_session.py after its docstring, verbatim."""
    example = EXAMPLE.read_text()
    assert example.endswith(_readme_snippet())
    assert FULL in example


def test_the_readme_example_runs_on_arrays_and_its_warnings_show(capsys):
    code = EXAMPLE.read_text().replace(FULL, SHORT_LINE.format(**SHORT))
    namespace: dict = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exec(compile(code, str(EXAMPLE), "exec"), namespace)
    ours = [w for w in caught if issubclass(w.category, ft.ForcetuneWarning)]
    quality = [str(w.message) for w in ours if issubclass(w.category, ft.DataQualityWarning)]
    (two,) = [m for m in quality if "only 2 measured periods" in m]
    # At the example's own line, in the API's words; the list keeps the CLI's.
    assert {w.filename for w in ours} == {str(EXAMPLE)}
    assert "design_excitation(periods=4)" in two and "--periods" not in two
    assert any("only 2 measured periods" in w for w in namespace["model"].warnings)
    assert namespace["model"].structure.m_st == pytest.approx(150.0, rel=1e-2)
    h_c, h_f = namespace["h_control"], namespace["h_forcetune"]
    assert abs(h_c / h_f - 1).max() < 1e-9
    out = capsys.readouterr().out
    assert "G_y, python-control vs forcetune" in out and "inner loop, python-control" in out


def test_the_notebook_runs(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    nb = json.loads(NOTEBOOK.read_text())
    cells = ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]
    assert cells[0].startswith("# Parameters")
    params = "PERIODS = {periods}\nSTARTS = {starts}\nMC_DRAWS = {mc_draws}\nRIG = 'peaking-loop'"
    namespace: dict = {}
    with warnings.catch_warnings(record=True) as caught:
        for code in [params.format(**SHORT), *cells[1:]]:
            exec(compile(code, str(NOTEBOOK), "exec"), namespace)
    assert namespace["tuned"].coefficients.g_y.dt == 1 / 1024.0
    assert any(issubclass(w.category, ft.DataQualityWarning) for w in caught)


def test_mypy_strict_passes_the_example_and_catches_three_misuses(tmp_path):
    """mypy --strict on the example (0 errors) and on three deliberate misuses (each
    caught, on its line).  forcetune is found from its source tree (an editable install's
    import hook is invisible to mypy) and checked for its types, not its own errors."""
    package_root = Path(ft.__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--follow-imports=silent",
         "--cache-dir", str(tmp_path / "cache"), "--no-error-summary", "--hide-error-context",
         str(EXAMPLE), str(MISUSE)],
        capture_output=True, text=True, env={"MYPYPATH": str(package_root), "PATH": ""},
        cwd=tmp_path,
    )  # fmt: skip
    errors = [ln for ln in out.stdout.splitlines() if ": error:" in ln]
    assert [e for e in errors if "api_session.py" in e] == []
    caught = sorted(int(m.group(1)) for e in errors if (m := re.search(r"api_misuse\.py:(\d+):", e)))
    marked = [i for i, ln in enumerate(MISUSE.read_text().splitlines(), 1) if "# misuse:" in ln]
    assert len(marked) == 3 and caught == marked, out.stdout + out.stderr
