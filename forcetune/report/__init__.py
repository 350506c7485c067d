"""The post-test report: one self-contained HTML file (and optionally its PDF).

- :mod:`~forcetune.report.gather`: everything the report shows, computed from the logs
  and files (:func:`gather`, :class:`ReportData`), and the check that a model,
  coefficient or verify file belongs to the logs;
- :mod:`~forcetune.report.figures`: the report's own figures (force tracking, time
  histories, perturbation spread); the excitation and FRF figures are those of
  :mod:`forcetune.excitation` and :mod:`forcetune.sysid.plot`;
- :mod:`~forcetune.report.sections`: each section's HTML from the gathered data;
- :mod:`~forcetune.report.markup`: escaping, number formats, tables, inline SVG figures;
- :mod:`~forcetune.report.html`: the page (CSS, print CSS, no script, no external fetch);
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
