"""Rig files: the test setup (actuator, servovalve, inner controller, structure, added
compliance, sensors, limits) as validated, frozen dataclasses.

``load_rig("paper-case1")`` gives a bundled rig, ``load_rig("my-rig.toml")`` reads a file;
:func:`bundled_rigs` lists what ships with forcetune.
"""

from forcetune.rig.bundled import (
    DEFAULT_RIG,
    bundled_rig_names,
    bundled_rigs,
    load_bundled_rig,
    load_rig,
)
from forcetune.rig.file import FORMAT, SCHEMA, dumps_rig, parse_rig, read_rig_file
from forcetune.rig.rig import (
    Actuator,
    Compliance,
    Controller,
    Limits,
    Nonlinear,
    Rig,
    Sensor,
    Sensors,
    Servovalve,
    Structure,
)

__all__ = [
    "DEFAULT_RIG",
    "FORMAT",
    "SCHEMA",
    "Actuator",
    "Compliance",
    "Controller",
    "Limits",
    "Nonlinear",
    "Rig",
    "Sensor",
    "Sensors",
    "Servovalve",
    "Structure",
    "bundled_rig_names",
    "bundled_rigs",
    "dumps_rig",
    "load_bundled_rig",
    "load_rig",
    "parse_rig",
    "read_rig_file",
]
