"""Drives for force histories known in advance: zero-delay commands and their iteration.

For a desired force known before the test, the command can be computed offline from the
identified models with no delay at all (:func:`design_drive`), and what the models get
wrong (and the rig's nonlinearity) driven out by playing it, measuring and correcting
(:func:`measure_run`, :func:`next_drive`).

- :mod:`~forcetune.drive.layout`: lead, record, tail, fades, FFT length;
- :mod:`~forcetune.drive.band`: the controlled band and the command's roll-off;
- :mod:`~forcetune.drive.inner_loop`: measured inner loop where measured, refit elsewhere;
- :mod:`~forcetune.drive.response`: force, piston and command per unit of drive;
- :mod:`~forcetune.drive.design`: the zero-delay drive;
- :mod:`~forcetune.drive.limits`: every rig limit, with the time and the amount;
- :mod:`~forcetune.drive.force_error`: J1-J3, in and outside the band, noise floors;
- :mod:`~forcetune.drive.measure`: a logged run of a drive;
- :mod:`~forcetune.drive.update`, :mod:`~forcetune.drive.verdict`,
  :mod:`~forcetune.drive.iteration`: the next drive, and when to stop;
- :mod:`~forcetune.drive.file`: drive directories.
"""

from forcetune.drive.band import DriveBand, drive_band
from forcetune.drive.design import design_drive
from forcetune.drive.drive import Drive
from forcetune.drive.file import FILES, FORMAT, drive_paths, load_drive, save_drive
from forcetune.drive.force_error import ForceError, force_error
from forcetune.drive.inner_loop import InnerLoopEstimate, inner_loop_estimate
from forcetune.drive.iteration import IterationStep, next_drive
from forcetune.drive.layout import DriveLayout, drive_layout
from forcetune.drive.limits import LimitPeak
from forcetune.drive.measure import DriveRun, measure_run
from forcetune.drive.response import KINDS, DriveResponse, drive_response
from forcetune.drive.update import DEFAULT_GAIN, DEFAULT_SMOOTHING_HZ
from forcetune.drive.verdict import Verdict, judge

__all__ = [
    "DEFAULT_GAIN",
    "DEFAULT_SMOOTHING_HZ",
    "FILES",
    "FORMAT",
    "KINDS",
    "Drive",
    "DriveBand",
    "DriveLayout",
    "DriveResponse",
    "DriveRun",
    "ForceError",
    "InnerLoopEstimate",
    "IterationStep",
    "LimitPeak",
    "Verdict",
    "design_drive",
    "drive_band",
    "drive_layout",
    "drive_paths",
    "drive_response",
    "force_error",
    "inner_loop_estimate",
    "judge",
    "load_drive",
    "measure_run",
    "next_drive",
    "save_drive",
]
