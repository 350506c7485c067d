"""Per-sample logs as other loggers write them, through the OFFICIAL writers.

One message per sample on one topic, ``/daq/sample``, holding all six channels in the
shape a DAQ bridge would use (nested header with a stamp, an array, raw units):

=========  ============================  ==============  ======================
signal     field                         raw unit        type
=========  ============================  ==============  ======================
``x_cmd``  ``position[0]``               mm              float64 (array)
``x_p``    ``position[1]``               mm              float64 (array)
``x_st``   ``position[2]``               mm              float64 (array)
``f``      ``load.force``                kN              float64 (nested)
``u``      ``valve``                     V               float32
``dp``     ``dp_raw``                    0.1 kPa counts  int32 (varint in protobuf)
=========  ============================  ==============  ======================

plus ``header.stamp`` (sec + nanosec; protobuf: ``google.protobuf.Timestamp``) and
``header.frame_id`` (a string, so the ROS 2 message has a variable layout in principle).

Writers: ``mcap.writer.Writer`` for JSON (``jsonschema``), ``mcap_protobuf.writer.Writer``
(message class built at run time from a descriptor, as a logger with generated code
would have it), ``mcap_ros2.writer.Writer`` for ROS 2 CDR.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from forcetune.logs import Log, Signal

TOPIC = "/daq/sample"

#: The channel map matching these files (TOML text).
CHANNEL_MAP = """\
format = "forcetune.channel_map/1"

[time]
source = "header.stamp"

[signals.x_cmd]
topic = "/daq/sample"
field = "position[0]"
scale = 0.001
unit = "m"

[signals.x_p]
topic = "/daq/sample"
field = "position[1]"
scale = 0.001
unit = "m"

[signals.x_st]
topic = "/daq/sample"
field = "position[2]"
scale = 0.001
unit = "m"

[signals.f]
topic = "/daq/sample"
field = "load.force"
scale = 1000.0
unit = "N"

[signals.u]
topic = "/daq/sample"
field = "valve"
unit = "V"

[signals.dp]
topic = "/daq/sample"
field = "dp_raw"
scale = 100.0
offset = -1.0e5
unit = "Pa"
"""

#: Raw value = (SI value - offset) / scale, per signal.
RAW = {
    "x_cmd": ("position", 0, 0.001, 0.0),
    "x_p": ("position", 1, 0.001, 0.0),
    "x_st": ("position", 2, 0.001, 0.0),
    "f": ("force", None, 1000.0, 0.0),
    "u": ("valve", None, 1.0, 0.0),
    "dp": ("dp_raw", None, 100.0, -1.0e5),
}

JSON_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "daq.RigSample",
    "type": "object",
    "properties": {
        "header": {
            "type": "object",
            "properties": {
                "stamp": {
                    "type": "object",
                    "properties": {"sec": {"type": "integer"}, "nanosec": {"type": "integer"}},
                },
                "frame_id": {"type": "string"},
            },
        },
        "position": {"type": "array", "items": {"type": "number"}},
        "load": {"type": "object", "properties": {"force": {"type": "number"}}},
        "valve": {"type": "number"},
        "dp_raw": {"type": "integer"},
        "status": {"type": "string"},
    },
}

ROS2_MSGDEF = """\
std_msgs/Header header
float64[3] position
daq_msgs/Load load
float32 valve
int32 dp_raw
float64[] spare
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: daq_msgs/Load
float64 force
"""

PROTO = {
    "name": "daq/rig_sample.proto",
    "package": "daq",
    "dependency": ["google/protobuf/timestamp.proto"],
}


def rig_log(
    duration_s: float = 2.0,
    fs: float = 2000.0,
    *,
    t0_ns: int = 1_700_000_000_000_000_000,
    seed: int = 1,
) -> Log:
    """Six channels, values already quantised to what the raw encodings can carry exactly
    (so a round trip is exact: float32 valve, integer dp counts)."""
    rng = np.random.default_rng(seed)
    n = round(duration_s * fs)
    t = np.arange(n) / fs
    sig = {}
    for k, name in enumerate(["x_cmd", "x_p", "x_st"]):
        sig[name] = 1e-3 * (np.sin(2 * np.pi * (1.5 + k) * t) + 1e-3 * rng.standard_normal(n))
    sig["f"] = 2e3 * np.sin(2 * np.pi * 3.25 * t) + rng.standard_normal(n)
    sig["u"] = np.sin(2 * np.pi * 5 * t).astype(np.float32).astype(np.float64)
    sig["dp"] = np.round(5e5 * np.sin(2 * np.pi * 2 * t) / 100.0) * 100.0 - 1.0e5
    units = {"x_cmd": "m", "x_p": "m", "x_st": "m", "f": "N", "u": "V", "dp": "Pa"}
    return Log({k: Signal(k, v, fs, t0_ns, units[k]) for k, v in sig.items()})


def raw_columns(log: Log) -> dict[str, np.ndarray]:
    """The raw values a logger would store: position (n, 3) mm, force kN, valve V, dp counts."""
    s = log.signals
    pos = np.column_stack([s[n].values / 1e-3 for n in ("x_cmd", "x_p", "x_st")])
    return {
        "position": pos,
        "force": s["f"].values / 1e3,
        "valve": s["u"].values.astype(np.float32),
        "dp_raw": np.round((s["dp"].values + 1.0e5) / 100.0).astype(np.int64),
    }


def expected(log: Log, name: str) -> np.ndarray:
    """What the reader must return for ``name``: raw * scale + offset, in float64."""
    raw = raw_columns(log)
    field, idx, scale, offset = RAW[name]
    v = raw[field] if idx is None else raw[field][:, idx]
    return np.asarray(v, dtype=np.float64) * scale + offset


def stamps_ns(log: Log) -> np.ndarray:
    s = next(iter(log.signals.values()))
    return s.t0_ns + np.round(np.arange(s.n) * 1e9 / s.sample_rate_hz).astype(np.int64)


def _times(log, stamps, log_times):
    st = stamps_ns(log) if stamps is None else np.asarray(stamps, dtype=np.int64)
    lt = st if log_times is None else np.asarray(log_times, dtype=np.int64)
    return st, lt


def write_json(
    path, log: Log, *, stamps=None, log_times=None, chunk_size: int = 1 << 20, schema: bool = True
) -> Path:
    """Per-sample JSON messages through ``mcap.writer.Writer``."""
    from mcap.writer import Writer

    raw = raw_columns(log)
    st, lt = _times(log, stamps, log_times)
    pos = raw["position"].tolist()
    force = raw["force"].tolist()
    valve = raw["valve"].astype(np.float64).tolist()
    dp = raw["dp_raw"].tolist()
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size)
        w.start(profile="", library="test-json-logger")
        sid = (
            w.register_schema("daq.RigSample", "jsonschema", json.dumps(JSON_SCHEMA).encode())
            if schema
            else 0
        )
        cid = w.register_channel(TOPIC, "json", sid)
        dumps = json.JSONEncoder(separators=(",", ":")).encode
        for i, (s, t) in enumerate(zip(st.tolist(), lt.tolist(), strict=True)):
            msg = {
                "header": {"stamp": {"sec": s // 10**9, "nanosec": s % 10**9}, "frame_id": "daq"},
                "position": pos[i],
                "load": {"force": force[i]},
                "valve": valve[i],
                "dp_raw": dp[i],
                "status": "ok",
            }
            w.add_message(cid, log_time=t, data=dumps(msg).encode(), publish_time=t, sequence=i)
        w.finish()
    return Path(path)


def proto_class():
    """The protobuf message class ``daq.RigSample``, built from a descriptor at run time."""
    from google.protobuf import descriptor_pb2, descriptor_pool, timestamp_pb2
    from google.protobuf.message_factory import GetMessageClass

    pool = descriptor_pool.DescriptorPool()
    ts = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.Timestamp.DESCRIPTOR.file.CopyToProto(ts)
    pool.Add(ts)
    f = descriptor_pb2.FileDescriptorProto(syntax="proto3", **PROTO)
    F = descriptor_pb2.FieldDescriptorProto
    hdr = f.message_type.add(name="Header")
    hdr.field.add(
        name="stamp",
        number=1,
        type=F.TYPE_MESSAGE,
        type_name=".google.protobuf.Timestamp",
        label=F.LABEL_OPTIONAL,
    )
    hdr.field.add(name="frame_id", number=2, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    load = f.message_type.add(name="Load")
    load.field.add(name="force", number=1, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL)
    m = f.message_type.add(name="RigSample")
    m.field.add(
        name="header",
        number=1,
        type=F.TYPE_MESSAGE,
        type_name=".daq.Header",
        label=F.LABEL_OPTIONAL,
    )
    m.field.add(name="position", number=2, type=F.TYPE_DOUBLE, label=F.LABEL_REPEATED)
    m.field.add(
        name="load", number=3, type=F.TYPE_MESSAGE, type_name=".daq.Load", label=F.LABEL_OPTIONAL
    )
    m.field.add(name="valve", number=4, type=F.TYPE_FLOAT, label=F.LABEL_OPTIONAL)
    m.field.add(name="dp_raw", number=5, type=F.TYPE_INT32, label=F.LABEL_OPTIONAL)
    m.field.add(name="status", number=6, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    pool.Add(f)
    return GetMessageClass(pool.FindMessageTypeByName("daq.RigSample"))


def write_protobuf(
    path, log: Log, *, stamps=None, log_times=None, chunk_size: int = 1 << 20
) -> Path:
    """Per-sample protobuf messages through ``mcap_protobuf.writer.Writer``."""
    from mcap_protobuf.writer import Writer

    cls = proto_class()
    raw = raw_columns(log)
    st, lt = _times(log, stamps, log_times)
    pos = raw["position"].tolist()
    force = raw["force"].tolist()
    valve = raw["valve"].astype(np.float64).tolist()
    dp = raw["dp_raw"].tolist()
    with open(path, "wb") as fh, Writer(fh, chunk_size=chunk_size) as w:
        msg = cls()
        for i, (s, t) in enumerate(zip(st.tolist(), lt.tolist(), strict=True)):
            msg.Clear()
            msg.header.stamp.seconds = s // 10**9
            msg.header.stamp.nanos = s % 10**9
            msg.header.frame_id = "daq"
            msg.position.extend(pos[i])
            msg.load.force = force[i]
            msg.valve = valve[i]
            msg.dp_raw = dp[i]
            msg.status = "ok"
            w.write_message(TOPIC, msg, log_time=t, publish_time=t, sequence=i)
    return Path(path)


def write_ros2(
    path,
    log: Log,
    *,
    stamps=None,
    log_times=None,
    chunk_size: int = 1 << 20,
    spare=None,
    frame_ids=None,
) -> Path:
    """Per-sample ROS 2 CDR messages through ``mcap_ros2.writer.Writer``.

    ``spare`` (a list of lists) fills the variable-length ``float64[] spare`` field;
    ``frame_ids`` varies the header string; both change the message layout.
    """
    from mcap_ros2.writer import Writer

    raw = raw_columns(log)
    st, lt = _times(log, stamps, log_times)
    pos = raw["position"].tolist()
    force = raw["force"].tolist()
    valve = raw["valve"].astype(np.float64).tolist()
    dp = raw["dp_raw"].tolist()
    with open(path, "wb") as fh, Writer(fh, chunk_size=chunk_size) as w:
        schema = w.register_msgdef("daq_msgs/msg/RigSample", ROS2_MSGDEF)
        for i, (s, t) in enumerate(zip(st.tolist(), lt.tolist(), strict=True)):
            msg = {
                "header": {
                    "stamp": {"sec": s // 10**9, "nanosec": s % 10**9},
                    "frame_id": "daq" if frame_ids is None else frame_ids[i],
                },
                "position": pos[i],
                "load": {"force": force[i]},
                "valve": valve[i],
                "dp_raw": dp[i],
                "spare": [] if spare is None else spare[i],
            }
            w.write_message(TOPIC, schema, msg, log_time=t, publish_time=t, sequence=i)
    return Path(path)
