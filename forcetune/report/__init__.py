"""The post-test report: one self-contained HTML file (and optionally its PDF).

- :mod:`~forcetune.report.gather`: everything the report shows, computed from the logs
  and files (:func:`gather`, :class:`ReportData`), and the check that a model,
  coefficient or verify file belongs to the logs;
- :mod:`~forcetune.report.units`: one display unit per quantity for the whole page;
- :mod:`~forcetune.report.charts`: what a figure shows (panels of lines over a time or a
  log-frequency axis), independent of how it is drawn;
- :mod:`~forcetune.report.figures`: every figure of the report as charts, in the page's
  units and the field's conventions (dB, log frequency, phase error against the delay);
- :mod:`~forcetune.report.static`: a chart as a matplotlib figure (print, no script);
- :mod:`~forcetune.report.interactive`: a chart as JSON for the page's script, and the
  vendored uPlot and ``charts.js`` (zoom, pan, cursor readout, toggles, dB/linear);
- :mod:`~forcetune.report.encode`: time histories at full resolution in compact text;
- :mod:`~forcetune.report.sections`: each section's HTML from the gathered data;
- :mod:`~forcetune.report.markup`: escaping, number formats, tables, the figures;
- :mod:`~forcetune.report.html`: the page (CSS, print CSS, inline scripts, a CSP by hash);
- :mod:`~forcetune.report.verify_record`: reading ``forcetune.verify/1`` files;
- :mod:`~forcetune.report.pdf`: print to PDF through headless Chromium.

:func:`forcetune.pipeline.report.report` reads the files and writes the report.
"""

from forcetune.report.gather import FileRef, Note, ReportData, check_belongs, gather
from forcetune.report.html import SECTIONS, render
from forcetune.report.verify_record import VerifyRecord, load_verify

__all__ = [
    "SECTIONS",
    "FileRef",
    "Note",
    "ReportData",
    "VerifyRecord",
    "check_belongs",
    "gather",
    "load_verify",
    "render",
]
