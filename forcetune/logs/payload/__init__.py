"""Bulk decoders of message payloads: many messages of one buffer at a time.

- :mod:`~forcetune.logs.payload.fields`: what a reader asks of a decoder
  (:class:`~forcetune.logs.payload.fields.Want`) and what it gets back
  (:class:`~forcetune.logs.payload.fields.Decoded`);
- one decoder per message encoding: :mod:`~forcetune.logs.payload.json_fields`,
  :mod:`~forcetune.logs.payload.protobuf_fields` (on
  :mod:`~forcetune.logs.payload.protowire`, the protobuf wire format) and
  :mod:`~forcetune.logs.payload.cdr_fields` (ROS 2);
- :mod:`~forcetune.logs.payload.numbers`: decimal number tokens to float64 or int64,
  exactly, in bulk.

A new encoding is one new module here, built like its siblings.
"""
