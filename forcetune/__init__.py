"""forcetune: dynamic force control with servo-hydraulic actuators and added compliance.

The workflow is excite -> run the rig (or the bundled simulator) -> identify -> tune ->
verify -> report.  Every stage is an importable function; the ``forcetune`` command line
is a thin layer over them.  The main steps on plain data (:mod:`forcetune.api`) are
available here, imported on first use so that ``import forcetune`` stays cheap:
:func:`design_excitation`, :func:`simulate`, :func:`log_from_arrays`, :func:`identify`,
:func:`tune`, :func:`verify`, with :class:`TuneOptions`; the errors and warning
categories they raise and issue (:mod:`forcetune.errors`) are here too.
"""

import sys
import types
from typing import TYPE_CHECKING

from forcetune.errors import (
    DataQualityWarning,
    ForcetuneError,
    ForcetuneWarning,
    InputError,
    LimitsWarning,
    Refused,
    RobustnessWarning,
)

if TYPE_CHECKING:  # what a type checker sees of the names loaded on first use
    from forcetune.api import design_excitation as design_excitation
    from forcetune.api import identify as identify
    from forcetune.api import log_from_arrays as log_from_arrays
    from forcetune.api import simulate as simulate
    from forcetune.api import tune as tune
    from forcetune.api import verify as verify
    from forcetune.compensator.options import TuneOptions as TuneOptions

__version__ = "0.1.0"

_API = ("design_excitation", "identify", "log_from_arrays", "simulate", "tune", "verify")
_LAZY = {**{name: "forcetune.api" for name in _API}, "TuneOptions": "forcetune.compensator.options"}

__all__ = [
    "DataQualityWarning",
    "ForcetuneError",
    "ForcetuneWarning",
    "InputError",
    "LimitsWarning",
    "Refused",
    "RobustnessWarning",
    "TuneOptions",
    "__version__",
    *_API,
]


class _Package(types.ModuleType):
    """The package, whose name ``verify`` is the API's function, not the subpackage.

    Importing the subpackage :mod:`forcetune.verify` (``from forcetune.verify.check import
    ...``) would set the package's attribute ``verify`` to it; that one assignment is left
    out, so ``forcetune.verify(...)`` is :func:`forcetune.api.verify` whatever was imported
    first (the subpackage's modules stay importable by their full names).
    """

    def __setattr__(self, name: str, value: object) -> None:
        if name == "verify" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'forcetune' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted(__all__)
