"""forcetune: dynamic force control with servo-hydraulic actuators and added compliance.

The workflow is excite -> run the rig (or the bundled simulator) -> identify -> tune ->
verify -> report.  Every stage is an importable function; the ``forcetune`` command line
is a thin layer over them.  The main steps on plain data (:mod:`forcetune.api`) are
available here, imported on first use so that ``import forcetune`` stays cheap:
:func:`design_excitation`, :func:`simulate`, :func:`log_from_arrays`, :func:`identify`,
:func:`tune`, :func:`verify`.
"""

__version__ = "0.1.0"

_API = ("design_excitation", "identify", "log_from_arrays", "simulate", "tune", "verify")

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        from forcetune import api

        return getattr(api, name)
    raise AttributeError(f"module 'forcetune' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
