"""forcetune: dynamic force control with servo-hydraulic actuators and added compliance.

The workflow is excite -> run the rig (or the bundled simulator) -> identify -> tune ->
verify -> report.  Every stage is an importable function; the ``forcetune`` command line
is a thin layer over them.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
