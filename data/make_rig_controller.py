"""Make the bundled foreign-logger example: a multisine test as a rig controller exports it.

``python data/make_rig_controller.py`` (re)writes, next to this script:

- ``rig-controller-rig.toml``: the lab's rig file, paper-case2 run by a controller at
  4000 Hz with its outer loop and logger at 1000 Hz (not forcetune's 1024 Hz);
- ``rig-controller-excitation.json``: the multisine played, designed by
  ``forcetune excite`` for that rig (1 s periods: 1-20 Hz at 1 Hz spacing, 3 transient
  and 4 measured periods);
- ``rig-controller.csv``: the test simulated on that rig (``forcetune simulate``) and
  exported as the controller's logger does: ``;``-separated, time in s from the logger's
  start, positions in mm, the load cell in kN and **tension positive** (forcetune's
  ``f`` is compression positive, so the map reads it with ``scale = -1000.0``), a
  header line saying so, 4-5 decimals (0.1 um, 0.01 N);
- ``rig-controller-map.toml``: the channel map a user ends with, following README step 4
  (the starter map of ``forcetune info rig-controller.csv --suggest-map`` with its one
  edit, the force's sign).

Everything is seeded. The rig file and the map are the same on every run; the multisine's
crest-factor search is an iteration on FFTs, so another numpy or CPU can end it on a
neighbouring design (phases 1e-3 rad apart, crest factor 2e-5 apart), and the test then
differs in the last printed digit. ``tests/test_foreign_example.py`` checks the shipped
files against :func:`make`: the rig file and map exactly, the excitation's lines and
crest factor, and the CSV made from the *shipped* excitation to its last printed digit.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np

from forcetune.excitation import design_multisine
from forcetune.rig import load_rig, parse_rig
from forcetune.simulator import simulate

HERE = Path(__file__).resolve().parent
RIG_NAME = "lab-controller-1000hz"
#: The logger's header line (the columns and what they are).
HEADER = (
    "# Exported by the rig controller: 1000 Hz, multisine rig-controller-excitation.json;"
    " positions in mm, load cell in kN (tension positive)"
)
COLUMNS = "time_s;cmd_mm;piston_mm;struct_mm;force_kN"


def rig_text() -> str:
    """The lab's rig file: paper-case2 at 4000/1000 Hz."""
    text = load_rig("paper-case2").to_toml()
    edits = {
        'name = "paper-case2"': f'name = "{RIG_NAME}"',
        'description = "paper rig, structure with added dashpots (zeta 0.17)"':
            'description = "paper-case2 run by a controller at 4000 Hz, logging at 1000 Hz"',
    }  # fmt: skip
    for old, new in edits.items():
        assert old in text, old
        text = text.replace(old, new)
    for key, value in (("inner_rate_hz", "4000.0"), ("outer_rate_hz", "1000.0")):
        text = re.sub(rf"^{key} = [0-9.]+", f"{key} = {value}", text, count=1, flags=re.M)
    return text


def excitation(rig):
    """The multisine played (what ``forcetune excite --rig rig-controller-rig.toml
    --period 1 --band 1 20 --periods 4 --transient-periods 3 --fade 1`` designs)."""
    return design_multisine(
        sample_rate_hz=rig.controller.outer_rate_hz,
        period_s=1.0,
        band_hz=(1.0, 20.0),
        periods=4,
        transient_periods=3,
        fade_s=1.0,
        seed=0,
    )


def controller_csv(log) -> str:
    """The log as the controller's logger exports it (module docstring)."""
    fs, _, v = log.aligned(["x_cmd", "x_p", "x_st", "f"])
    t = np.arange(v.shape[1]) / fs
    rows = [
        f"{a:.3f};{b:.4f};{c:.4f};{d:.4f};{e:.5f}"
        for a, b, c, d, e in zip(t, 1e3 * v[0], 1e3 * v[1], 1e3 * v[2], -1e-3 * v[3], strict=True)
    ]
    return "\n".join([HEADER, COLUMNS, *rows]) + "\n"


MAP = """# Channel map for rig-controller.csv: the starter map of
# `forcetune info rig-controller.csv --suggest-map map.toml`, checked, with its one edit:
# the load cell logs tension positive and forcetune's f is compression positive, so its
# scale is -1000 (kN -> N, sign flipped).
format = "forcetune.channel_map/1"

[time]
source = "time_s"
unit = "s"

[csv]
delimiter = ";"

[signals.x_cmd]
column = "cmd_mm"
scale = 0.001
unit = "m"

[signals.x_p]
column = "piston_mm"
scale = 0.001
unit = "m"

[signals.x_st]
column = "struct_mm"
scale = 0.001
unit = "m"

[signals.f]
column = "force_kN"
scale = -1000.0
unit = "N"
"""


def make(played=None) -> dict[str, str]:
    """The example's files by name (text); ``played``, a :class:`Multisine`, is the
    excitation to simulate instead of designing it again."""
    rig = parse_rig(rig_text(), RIG_NAME)
    ms = excitation(rig) if played is None else played
    log = simulate(rig, ms, seed=0).log
    return {
        "rig-controller-rig.toml": rig_text(),
        "rig-controller-excitation.json": ms.to_json(),
        "rig-controller.csv": controller_csv(log),
        "rig-controller-map.toml": MAP,
    }


def main() -> None:
    for name, text in make().items():
        (HERE / name).write_text(text, encoding="utf-8")
        print(f"wrote {HERE / name} ({len(text.encode())} bytes)")


if __name__ == "__main__":
    sys.exit(main())
