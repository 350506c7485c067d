"""The MCAP container, and forcetune's own block layout in it.

- :mod:`~forcetune.logs.mcap.records`: record walking and parsing, chunk decompression
  and CRC checks, on the raw bytes;
- :mod:`~forcetune.logs.mcap.container`: a file opened for bulk reading
  (:func:`~forcetune.logs.mcap.container.open_mcap`): located through its summary or
  its data section, CRC-checked, chunk by chunk;
- :mod:`~forcetune.logs.mcap.layout`: topics, schemas and encodings of forcetune's
  layout, shared by the writer and the reader;
- :mod:`~forcetune.logs.mcap.signal_block`: the ``forcetune.SignalBlock`` message
  (``signal_block.proto``), encoded and decoded in bulk;
- :mod:`~forcetune.logs.mcap.reader` (:func:`read_log`) and
  :mod:`~forcetune.logs.mcap.writer` (:func:`write_log`): the block layout read and
  written.

Other loggers' MCAP layouts are read on top of the container by
:mod:`forcetune.logs.formats`.
"""
