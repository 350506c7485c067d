"""Readers of log formats, each giving the same :class:`~forcetune.logs.Log`.

- :mod:`~forcetune.logs.formats.dispatch`: :func:`open_log`, which picks the reader
  by the file (forcetune's block layout, per-sample MCAP, CSV);
- :mod:`~forcetune.logs.formats.per_sample`: other loggers' MCAP, one message per
  sample, through a channel map;
- :mod:`~forcetune.logs.formats.csv_log`: CSV exports through a channel map.

forcetune's own MCAP block layout is read by :mod:`forcetune.logs.mcap.reader`.  A new
format is one new module here and one branch of :func:`open_log`.
"""
