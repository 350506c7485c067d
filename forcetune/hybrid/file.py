"""Numerical substructure files (TOML, ``format = "forcetune.substructure/1"``).

A shear frame above the physical storey, given storey by storey::

    format = "forcetune.substructure/1"
    name = "three-storey-frame"
    description = "..."

    [storeys]                    # the numerical storeys, bottom up (the physical one is storey 1)
    masses_kg = [60.0, 45.0]
    stiffnesses_n_per_m = [24000.0, 16000.0]   # storey j joins storey j-1 (the first: the physical one)
    dampers_n_s_per_m = [30.0, 20.0]           # optional storey dashpots (or [damping])

or any linear model as matrices, with the DOF that couples to the physical structure::

    [matrices]
    mass_kg = [[60.0, 0.0], [0.0, 45.0]]
    stiffness_n_per_m = [[40000.0, -16000.0], [-16000.0, 16000.0]]   # coupling not included
    damping_n_s_per_m = [[...], [...]]         # optional (or [damping])
    labels = ["storey 2", "storey 3"]          # optional
    [interface]
    dof = 1                      # counted from 1
    stiffness_n_per_m = 24000.0  # k_c between the physical DOF and this one
    damping_n_s_per_m = 0.0      # c_c (optional)

Damping, unless given as storey dashpots or a matrix (exactly one way)::

    [damping]
    kind = "rayleigh"            # C = a M + b K with the interface held (and c_c = b k_c)
    mass_coefficient_per_s = 0.2
    stiffness_coefficient_s = 0.001
    # kind = "modal": ratios = [0.02, 0.02] (one per mode with the interface held, or one
    #                 for all); kind = "none": undamped

The ground motion (optional; by default the bundled record)::

    [ground_motion]
    record = "kanai-tajimi"      # .AT2, or a CSV/NPZ/MAT table of time and acceleration,
                                 # relative to this file; or the bundled record's name
    scale = 1.0
    baseline = "linear"          # none | mean | linear | quadratic
    taper_s = 0.5
    duration_s = 20.0            # optional: the record's first 20 s
    influence = [1.0, 1.0]       # optional: a_g's influence on each numerical DOF
    time_column = "t", value_column = "acc", time_unit = "s", value_unit = "g"   # tables

Units are in the key names (SI).  Validation is strict, as for rig files
(:mod:`forcetune.rig.file`): an unknown or missing key, a value of the wrong type or out of
its physical range (:mod:`forcetune.ranges`), a singular or non-positive mass matrix, a
stiffness that leaves a DOF unrestrained, an interface DOF that does not exist, two
damping descriptions: one line naming the file and the key, exit status 2.
"""

from __future__ import annotations

import math
import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from forcetune import ranges
from forcetune.errors import InputError
from forcetune.hybrid.substructure import (
    GroundMotion,
    NumericalSubstructure,
    check_matrices,
    undamped_modes,
)

FORMAT = "forcetune.substructure/1"
DAMPING_KINDS = ("rayleigh", "modal", "none")

_TOP = {"format", "name", "description", "storeys", "matrices", "interface", "damping",
        "ground_motion"}  # fmt: skip
_STOREYS = {"masses_kg", "stiffnesses_n_per_m", "dampers_n_s_per_m"}
_MATRICES = {"mass_kg", "stiffness_n_per_m", "damping_n_s_per_m", "labels"}
_INTERFACE = {"dof", "stiffness_n_per_m", "damping_n_s_per_m"}
_DAMPING = {"kind", "mass_coefficient_per_s", "stiffness_coefficient_s", "ratios"}
_GROUND = {"record", "scale", "baseline", "taper_s", "duration_s", "influence", "time_column",
           "value_column", "time_unit", "value_unit"}  # fmt: skip
_COLUMNS = ("time_column", "value_column", "time_unit", "value_unit")

#: Rayleigh coefficients: the mass-proportional one (1/s) and the stiffness-proportional
#: one (s), at most what damps a 0.1 Hz or 1 kHz mode critically ten times over.
RAYLEIGH_MASS = ranges.PhysicalRange("mass-proportional damping coefficient", "1/s", 0.0, 1e2)
RAYLEIGH_STIFFNESS = ranges.PhysicalRange(
    "stiffness-proportional damping coefficient", "s", 0.0, 1.0
)


def _keys(src: str, where: str, table: Any, allowed: set[str]) -> dict:
    if not isinstance(table, dict):
        raise InputError(f"{src}: [{where}] must be a table")
    for k in table:
        if k not in allowed:
            raise InputError(
                f"{src}: [{where}] unknown key {k!r} (known: {', '.join(sorted(allowed))})"
            )
    return table


def _number(src: str, key: str, v: Any, rng: ranges.PhysicalRange, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{src}: {key} = {v!r}: must be a number ({rng.unit})")
    x = float(v)
    if not rng.contains(x) or (positive and x <= 0):
        what = rng.describe() + (" (above 0)" if positive and not rng.lo_open else "")
        raise InputError(f"{src}: {key} = {v!r}: must be a {what}")
    return x


def _vector(src: str, key: str, v: Any, rng: ranges.PhysicalRange, positive: bool) -> np.ndarray:
    if not isinstance(v, list) or not v:
        raise InputError(f"{src}: {key} must be a non-empty list of numbers")
    return np.array([_number(src, f"{key}[{i}]", x, rng, positive) for i, x in enumerate(v, 1)])


def _matrix(src: str, key: str, v: Any, rng: ranges.PhysicalRange) -> np.ndarray:
    """A square matrix given as rows; entries may be negative (off the diagonal), each
    within the range by magnitude."""
    if not isinstance(v, list) or not v or not all(isinstance(r, list) for r in v):
        raise InputError(f"{src}: {key} must be a list of rows (a square matrix)")
    n = len(v)
    out = np.zeros((n, n))
    for i, row in enumerate(v):
        if len(row) != n:
            raise InputError(
                f"{src}: {key} row {i + 1} has {len(row)} entries; the matrix is {n}x{n}"
            )
        for j, x in enumerate(row):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise InputError(f"{src}: {key}[{i + 1}][{j + 1}] = {x!r}: must be a finite number")
            if abs(x) > rng.hi:
                raise InputError(
                    f"{src}: {key}[{i + 1}][{j + 1}] = {x!r}: beyond a {rng.describe()}"
                )
            out[i, j] = float(x)
    return out


def _storeys(src: str, t: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Mass, held stiffness and (if dashpots are given) held damping of a shear frame,
    and the coupling spring and dashpot (the first storey's)."""
    for k in ("masses_kg", "stiffnesses_n_per_m"):
        if k not in t:
            raise InputError(f"{src}: [storeys] missing key {k!r}")
    m = _vector(src, "storeys.masses_kg", t["masses_kg"], ranges.MASS, True)
    k = _vector(
        src, "storeys.stiffnesses_n_per_m", t["stiffnesses_n_per_m"], ranges.STIFFNESS, True
    )
    if k.size != m.size:
        raise InputError(
            f"{src}: [storeys] {m.size} masses but {k.size} stiffnesses (one per storey)"
        )
    c = None
    if "dampers_n_s_per_m" in t:
        c = _vector(src, "storeys.dampers_n_s_per_m", t["dampers_n_s_per_m"], ranges.DAMPING, False)
        if c.size != m.size:
            raise InputError(f"{src}: [storeys] {m.size} masses but {c.size} dampers")
    return m, k, c


def shear_frame(storey_values: np.ndarray) -> np.ndarray:
    """The held matrix of storey springs (or dashpots) ``s_1 .. s_n`` of a shear frame
    whose first storey joins the physical DOF: ``s_j`` joins DOF ``j-1`` and ``j``."""
    s = np.asarray(storey_values, dtype=float)
    n = s.size
    a = np.zeros((n, n))
    for j in range(n):
        a[j, j] += s[j]
        if j > 0:
            a[j - 1, j - 1] += s[j]
            a[j - 1, j] -= s[j]
            a[j, j - 1] -= s[j]
    return a


def _damping(
    src: str, t: dict, mass: np.ndarray, stiffness: np.ndarray, k_c: float
) -> tuple[np.ndarray, float, str]:
    """Held damping matrix, coupling dashpot and a description, from ``[damping]``."""
    kind = t.get("kind")
    if kind not in DAMPING_KINDS:
        raise InputError(f"{src}: [damping] kind = {kind!r}: choose {', '.join(DAMPING_KINDS)}")
    n = mass.shape[0]
    wanted = {"rayleigh": {"kind", "mass_coefficient_per_s", "stiffness_coefficient_s"},
              "modal": {"kind", "ratios"}, "none": {"kind"}}[kind]  # fmt: skip
    for k in t:
        if k not in wanted:
            raise InputError(f"{src}: [damping] {k} does not apply to kind = {kind!r}")
    if kind == "none":
        return np.zeros((n, n)), 0.0, "undamped"
    if kind == "rayleigh":
        for k in ("mass_coefficient_per_s", "stiffness_coefficient_s"):
            if k not in t:
                raise InputError(f"{src}: [damping] missing key {k!r} (Rayleigh damping)")
        a = _number(
            src, "damping.mass_coefficient_per_s", t["mass_coefficient_per_s"], RAYLEIGH_MASS
        )
        b = _number(src, "damping.stiffness_coefficient_s", t["stiffness_coefficient_s"],
                    RAYLEIGH_STIFFNESS)  # fmt: skip
        return a * mass + b * stiffness, b * k_c, f"Rayleigh, C = {a:g} M + {b:g} K"
    if "ratios" not in t:
        raise InputError(f"{src}: [damping] missing key 'ratios' (modal damping)")
    ratios = t["ratios"]
    if isinstance(ratios, (int, float)) and not isinstance(ratios, bool):
        ratios = [ratios]
    z = _vector(src, "damping.ratios", ratios, ranges.DAMPING_RATIO, False)
    if z.size == 1:
        z = np.full(n, z[0])
    if z.size != n:
        raise InputError(f"{src}: [damping] {z.size} ratios for {n} modes (one per mode, or one)")
    f, phi = undamped_modes(mass, stiffness)
    w = 2 * math.pi * f
    mp = mass @ phi
    c = mp @ np.diag(2 * z * w) @ mp.T
    text = ", ".join(f"{100 * v:.3g} %" for v in z)
    return 0.5 * (c + c.T), 0.0, f"modal ({text} in the modes with the interface held)"


def parse_substructure(text: str, source: str = "substructure") -> NumericalSubstructure:
    """Read and validate a substructure file's text.

    Parameters
    ----------
    text : str
        TOML text.
    source : str
        The file's name, for messages (and the base of a relative record path).

    Returns
    -------
    NumericalSubstructure

    Raises
    ------
    InputError
        One line naming the file, the key and what is wrong.
    """
    src = source
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{src}: not valid TOML ({exc})") from None
    _keys(src, "top level", doc, _TOP)
    if doc.get("format") != FORMAT:
        raise InputError(
            f"{src}: format = {doc.get('format')!r}: a substructure file starts with"
            f" format = {FORMAT!r}"
        )
    for k in ("name", "description"):
        if k in doc and not isinstance(doc[k], str):
            raise InputError(f"{src}: {k} = {doc[k]!r}: must be a string")
    if ("storeys" in doc) == ("matrices" in doc):
        raise InputError(f"{src}: give the substructure as [storeys] or as [matrices], one of them")
    given_c = None
    if "storeys" in doc:
        t = _keys(src, "storeys", doc["storeys"], _STOREYS)
        if "interface" in doc:
            raise InputError(
                f"{src}: [interface] is for [matrices]; a frame of [storeys] couples its first"
                " storey to the physical one"
            )
        m, k, c = _storeys(src, t)
        mass, stiffness = np.diag(m), shear_frame(k)
        interface, k_c = 0, float(k[0])
        c_c = 0.0
        if c is not None:
            given_c, c_c = shear_frame(c), float(c[0])
        labels = tuple(f"storey {j + 2}" for j in range(m.size))
        storeys = True
    else:
        t = _keys(src, "matrices", doc["matrices"], _MATRICES)
        for key in ("mass_kg", "stiffness_n_per_m"):
            if key not in t:
                raise InputError(f"{src}: [matrices] missing key {key!r}")
        mass = _matrix(src, "matrices.mass_kg", t["mass_kg"], ranges.MASS)
        free_k = _matrix(
            src, "matrices.stiffness_n_per_m", t["stiffness_n_per_m"], ranges.STIFFNESS
        )
        n = mass.shape[0]
        if "interface" not in doc:
            raise InputError(f"{src}: [matrices] needs an [interface] (dof, stiffness_n_per_m)")
        it = _keys(src, "interface", doc["interface"], _INTERFACE)
        if "dof" not in it or "stiffness_n_per_m" not in it:
            raise InputError(f"{src}: [interface] needs dof and stiffness_n_per_m")
        dof = it["dof"]
        if isinstance(dof, bool) or not isinstance(dof, int):
            raise InputError(f"{src}: interface.dof = {dof!r}: must be a whole number (from 1)")
        if not 1 <= dof <= n:
            raise InputError(f"{src}: interface.dof = {dof}: the substructure has DOFs 1 to {n}")
        interface = dof - 1
        k_c = _number(src, "interface.stiffness_n_per_m", it["stiffness_n_per_m"],
                      ranges.STIFFNESS, True)  # fmt: skip
        c_c = _number(src, "interface.damping_n_s_per_m", it.get("damping_n_s_per_m", 0.0),
                      ranges.DAMPING)  # fmt: skip
        if free_k.shape != mass.shape:
            raise InputError(
                f"{src}: matrices.stiffness_n_per_m is {free_k.shape[0]}x{free_k.shape[0]}, the"
                f" mass matrix {n}x{n}"
            )
        stiffness = free_k.copy()
        stiffness[interface, interface] += k_c
        if "damping_n_s_per_m" in t:
            given_c = _matrix(src, "matrices.damping_n_s_per_m", t["damping_n_s_per_m"],
                              ranges.DAMPING)  # fmt: skip
            if given_c.shape != mass.shape:
                raise InputError(f"{src}: matrices.damping_n_s_per_m is not {n}x{n}")
            given_c = given_c.copy()
            given_c[interface, interface] += c_c
        elif "damping_n_s_per_m" in it:
            given_c = np.zeros_like(mass)
            given_c[interface, interface] = c_c
        labels = t.get("labels")
        if labels is None:
            labels = tuple(f"dof {j + 1}" for j in range(n))
        elif not (isinstance(labels, list) and len(labels) == n
                  and all(isinstance(s, str) and s for s in labels)):  # fmt: skip
            raise InputError(f"{src}: matrices.labels must be {n} non-empty strings")
        labels = tuple(labels)
        storeys = False
    # Mass and stiffness first: modal damping needs their modes.
    check_matrices(mass, np.zeros_like(mass), stiffness, src)
    if given_c is not None and "damping" in doc:
        raise InputError(
            f"{src}: damping given twice (storey dashpots or a damping matrix, and [damping]);"
            " give one"
        )
    if given_c is None:
        if "damping" not in doc:
            raise InputError(
                f'{src}: no damping: give [damping] (kind = "rayleigh", "modal" or "none"),'
                " storey dashpots or a damping matrix"
            )
        if not storeys and "damping_n_s_per_m" in doc.get("interface", {}):
            raise InputError(
                f"{src}: [damping] sets the interface's damping too; leave out"
                " interface.damping_n_s_per_m"
            )
        damping, c_c, damping_model = _damping(
            src, _keys(src, "damping", doc["damping"], _DAMPING), mass, stiffness, k_c
        )
    else:
        damping, damping_model = given_c, "viscous dashpots as given"
    ground, influence = _ground_motion(src, doc.get("ground_motion", {}), mass.shape[0])
    return NumericalSubstructure(
        mass=mass,
        damping=damping,
        stiffness=stiffness,
        interface=interface,
        coupling_stiffness=k_c,
        coupling_damping=c_c,
        influence=influence,
        labels=labels,
        ground_motion=ground,
        damping_model=damping_model,
        name=doc.get("name") or Path(source).stem,
        description=doc.get("description", ""),
        source=source,
        text=text,
        storeys=storeys,
    )


def _ground_motion(src: str, t: Any, n: int) -> tuple[GroundMotion, np.ndarray]:
    from forcetune.history import BASELINES

    t = _keys(src, "ground_motion", t, _GROUND)
    record = t.get("record", "kanai-tajimi")
    if not isinstance(record, str) or not record:
        raise InputError(f"{src}: ground_motion.record = {record!r}: must be a file name")
    scale = _number(src, "ground_motion.scale", t.get("scale", 1.0), ranges.SCALE)
    if scale == 0:
        raise InputError(f"{src}: ground_motion.scale = 0: the record would be zero")
    baseline = t.get("baseline", "linear")
    if baseline not in BASELINES:
        raise InputError(
            f"{src}: ground_motion.baseline = {baseline!r}: choose {', '.join(BASELINES)}"
        )
    taper = _number(src, "ground_motion.taper_s", t.get("taper_s", 0.5), ranges.DURATION)
    duration = None
    if "duration_s" in t:
        duration = _number(src, "ground_motion.duration_s", t["duration_s"], ranges.DURATION, True)
    columns = {}
    for k in _COLUMNS:
        if k in t:
            if not isinstance(t[k], str) or not t[k]:
                raise InputError(f"{src}: ground_motion.{k} = {t[k]!r}: must be a string")
            columns[k] = t[k]
    influence = np.ones(n)
    if "influence" in t:
        v = t["influence"]
        if not isinstance(v, list) or len(v) != n:
            raise InputError(f"{src}: ground_motion.influence must be {n} numbers (one per DOF)")
        influence = np.array(
            [
                _number(src, f"ground_motion.influence[{i}]", x, ranges.SCALE)
                for i, x in enumerate(v, 1)
            ]
        )
    if not Path(record).is_absolute() and record != "kanai-tajimi":
        base = Path(src).parent
        if (base / record).exists():
            record = str(base / record)
    return GroundMotion(record, scale, baseline, taper, duration, columns), influence


def _data():
    return resources.files("forcetune.hybrid") / "data"


def bundled_substructure_names() -> list[str]:
    """Names of the bundled substructures, sorted."""
    return sorted(p.name[: -len(".toml")] for p in _data().iterdir() if p.name.endswith(".toml"))


def load_substructure(name_or_path: str | os.PathLike) -> NumericalSubstructure:
    """A substructure from a file, or a bundled one by name.

    An existing file wins; a name with a path separator or a ``.toml`` suffix is always a
    path.

    Raises
    ------
    InputError
        Unknown name, missing or unreadable file, or an invalid substructure.
    """
    from forcetune.fileio import regular_file

    text_name = str(name_or_path)
    p = Path(text_name)
    is_path = p.exists() or os.sep in text_name or text_name.endswith(".toml")
    if not is_path:
        if text_name not in bundled_substructure_names():
            raise InputError(
                f"unknown substructure {text_name!r}: not a file, and not a bundled one"
                f" ({', '.join(bundled_substructure_names())})"
            )
        text = (_data() / f"{text_name}.toml").read_text(encoding="utf-8")
        return parse_substructure(text, f"bundled:{text_name}")
    if not p.exists():
        raise InputError(f"substructure file {p} does not exist")
    p = regular_file(p, "substructure file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"substructure file {p} is not readable ({exc})") from None
    return parse_substructure(text, str(p))
