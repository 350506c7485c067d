"""Test campaigns: many runs in one directory, their results cached, drift and re-tune advice.

- :mod:`~forcetune.campaign.directory`: the campaign directory and its registry;
- :mod:`~forcetune.campaign.config`: ``campaign.toml``, the settings;
- :mod:`~forcetune.campaign.work`: the work of one run (identify it, or evaluate a force run
  against its compensator);
- :mod:`~forcetune.campaign.cache`: per-run results by key, the logs' SHA-256;
- :mod:`~forcetune.campaign.drift`: trends, flags, predicted tracking;
- :mod:`~forcetune.campaign.assemble`: the runs in order, the table's rows;
- :mod:`~forcetune.campaign.table`: the table as CSV (and Parquet).

The stages that use them are in :mod:`forcetune.pipeline.campaign`.
"""
