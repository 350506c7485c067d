"""The bulk decoders agree bit for bit with the reference decoders.

The per-sample readers decode a chunk's payloads with numpy (number runs, SWAR number
parsing, vectorised protobuf walks); these tests hold them to what ``json.loads`` and
``google.protobuf`` give for the same bytes, on edge cases and on messages of mixed
layouts in one chunk.  Exactness is the only tolerance: every value must have the same
64 bits (NaN, -0.0 and integers beyond 2**53 included).
"""

from __future__ import annotations

import itertools
import json
import random
import struct

import numpy as np
import pytest

from forcetune.logs.channel_map import FieldPath
from forcetune.logs.payload.fields import Want, get_path
from forcetune.logs.payload.json_fields import JsonFields
from forcetune.logs.payload.numbers import parse_tokens
from forcetune.logs.payload.protowire import _varints_slow, varints

# -- numbers ---------------------------------------------------------------------------


def _reference_number(tok: bytes, as_int: bool, strict_json: bool):
    """What Python (or json.loads) makes of a token; None where it is not a number."""
    try:
        if strict_json:
            v = json.loads(tok)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v:
                return None  # NaN is a literal, never a number run
            if as_int and not isinstance(v, int):
                return None
            v = int(v) if as_int else float(v)
        else:
            v = int(tok) if as_int else float(tok)
    except (ValueError, OverflowError):
        return None
    if as_int and not -(2**63) <= v < 2**63:
        return None
    return v


def _tokens(seed: int) -> list[bytes]:
    rng = np.random.default_rng(seed)
    x = np.frombuffer(rng.bytes(8 * 6000), np.float64)
    x = x[np.isfinite(x)]
    y = rng.standard_normal(6000) * 10.0 ** rng.integers(-25, 25, 6000)
    toks = [repr(v) for v in np.concatenate([x, y]).tolist()]
    toks += [
        f"{v:.{p}e}"
        for v, p in zip(y[:2000].tolist(), rng.integers(0, 19, 2000).tolist(), strict=True)
    ]
    toks += [
        f"{v:.{p}E}"
        for v, p in zip(y[:500].tolist(), rng.integers(0, 5, 500).tolist(), strict=True)
    ]
    toks += [
        f"{v:.{p}f}"
        for v, p in zip(y[2000:4000].tolist(), rng.integers(0, 22, 2000).tolist(), strict=True)
    ]
    toks += [str(i) for i in rng.integers(-(2**63), 2**63 - 1, 2000, dtype=np.int64).tolist()]
    toks += [str(i) for i in rng.integers(0, 10**6, 500).tolist()]
    toks += [
        # zeros and signs: json.loads reads "-0" as the integer 0
        "0", "-0", "0.0", "-0.0", "-0e0", "0e-7", "0e9999", "-0.000",
        # integers beyond 2**53 and 2**64, as floats and as int64
        "9007199254740993", "9007199254740993.0", "18446744073709551615",
        "18446744073709551616", "123456789012345678901234", "-9223372036854775808",
        "9223372036854775807", "9223372036854775808",
        # exponents, extremes, subnormals, halfway cases
        "1E5", "-2.5e+3", "1e-0001", "1e00005", "5e-324", "2.4703282292062327e-324",
        "2.4703282292062328e-324", "2.2250738585072014e-308", "1.7976931348623157e308",
        "1.7976931348623159e308", "1e309", "9007199254740992.5", "9007199254740993.5",
        "0.1", "0.30000000000000004", "1e22", "1e23", "8.98846567431158e307",
        "1" * 24, "1" * 25, "-" + "9" * 23, "0." + "0" * 21 + "1",
        # not numbers, or not JSON numbers
        "00012", "+5", "1.", ".5", "-.5", "1.e5", "1e", "1e+", "--1", "1-2", "1e5e5",
        "1.2.3", "e5", "-", ".", "+", "1e5.0", "0x10", "12:", "1:5", "7/2",
    ]  # fmt: skip
    out = [t.encode() for t in toks]
    junk = random.Random(seed)
    alphabet = list(b"0123456789.eE+-") * 4 + list(b":/,a\x80\xff\x1e")
    for _ in range(3000):
        out.append(bytes(junk.choice(alphabet) for _ in range(junk.randint(1, 26))))
    return out


@pytest.mark.parametrize("as_int", [False, True])
@pytest.mark.parametrize("strict_json", [False, True])
def test_number_tokens_are_exactly_what_python_reads(as_int, strict_json):
    toks = _tokens(0)
    raw = np.frombuffer(b" ".join(toks), np.uint8)
    lens = np.array([len(t) for t in toks])
    starts = np.cumsum(lens + 1) - (lens + 1)
    v, ok = parse_tokens(raw, starts, lens, as_int=as_int, strict_json=strict_json)
    for i, tok in enumerate(toks):
        ref = _reference_number(tok, as_int, strict_json)
        if ref is None:
            assert not ok[i], tok
        else:
            assert ok[i], tok
            if as_int:
                assert v[i] == ref, tok
            else:  # the same 64 bits: -0.0 is not 0.0
                assert struct.pack("<d", v[i]) == struct.pack("<d", ref), tok


def test_varints_match_the_byte_by_byte_decoder():
    rng = np.random.default_rng(1)
    vals = rng.integers(0, 2**63, 4000, dtype=np.int64).astype(np.uint64)
    vals >>= rng.integers(0, 63, 4000).astype(np.uint64)
    vals = np.concatenate([vals, np.array([2**64 - 1, 2**63, 0, 127, 128], np.uint64)])
    out, pos = bytearray(), []
    for v in vals.tolist():
        pos.append(len(out))
        while True:
            b, v = v & 0x7F, v >> 7
            out.append(b | (0x80 if v else 0))
            if not v:
                break
    raw = np.frombuffer(bytes(out), np.uint8)
    got, n = varints(raw, np.array(pos), 10)
    assert np.array_equal(got, vals) and np.all(n > 0)
    junk = np.frombuffer(rng.bytes(20000), np.uint8)  # any bytes, near the end too
    at = rng.integers(0, junk.size, 5000)
    for width in (5, 10):
        a, na = varints(junk, at, width)
        b, nb = _varints_slow(junk, at, width)
        assert np.array_equal(na, nb) and np.array_equal(a[na > 0], b[nb > 0])


# -- JSON ------------------------------------------------------------------------------

WANTS = [
    Want(FieldPath.parse("position[0]")),
    Want(FieldPath.parse("position[2]")),
    Want(FieldPath.parse("load.force")),
    Want(FieldPath.parse("valve")),
    Want(FieldPath.parse("dp_raw")),
    Want(FieldPath.parse("m[1][0]")),
    Want(FieldPath.parse("t_ns"), "int"),
    Want(FieldPath.parse("header.stamp"), "stamp"),
]


def _number(rng: random.Random) -> str:
    kind = rng.random()
    if kind < 0.5:
        return repr(rng.gauss(0.0, 10.0 ** rng.randint(-6, 3)))
    if kind < 0.6:
        return f"{rng.gauss(0.0, 1.0):.{rng.randint(0, 12)}e}"
    if kind < 0.7:
        return str(rng.randint(-(2**70), 2**70))  # beyond 2**53 and 2**64
    return rng.choice(
        ["NaN", "Infinity", "-Infinity", "-0.0", "-0", "0", "1E-7", "2e+300", "5e-324"]
    )


def _message(rng: random.Random, i: int) -> bytes:
    """One message; most share a layout, the rest change it in the ways loggers do."""
    t = 1_700_000_000 * 10**9 + i * 500_000
    fields = [
        ("header", f'{{"stamp":{{"sec":{t // 10**9},"nanosec":{t % 10**9}}},"frame_id":"daq"}}'),
        ("position", f"[{_number(rng)},{_number(rng)},{_number(rng)}]"),
        ("load", f'{{"force":{_number(rng)}}}'),
        ("valve", _number(rng)),
        ("dp_raw", str(rng.randint(-5000, 5000))),
        ("m", f"[[{_number(rng)},2],[{_number(rng)},{_number(rng)}]]"),
        ("t_ns", str(t)),
        ("status", '"ok"'),
    ]
    change = rng.random()
    sep = ","
    if change < 0.05:
        rng.shuffle(fields)  # another key order
    elif change < 0.10:
        fields = [f for f in fields if f[0] != rng.choice(["valve", "load", "m", "t_ns"])]
    elif change < 0.13:
        fields.insert(3, ("note", '"v1.2 e5 \\"quoted\\" \\u00fc 10"'))  # numbers in strings
    elif change < 0.15:
        sep = ", "  # whitespace
    elif change < 0.17:
        fields[3] = ("valve", rng.choice(["null", "true", '"n/a"', "01", "+1", "1.", "[1]"]))
    elif change < 0.18:
        fields[0] = ("header", '{"stamp":{"sec":1,"nanosec":2.5}}')  # a fraction of a ns
    text = "{" + sep.join(f'"{k}":{v}' for k, v in fields) + "}"
    return text.encode()


def _reference_json(payload: bytes, want: Want):
    """(present, value) from json.loads, or "failed"; raises for a non-numeric field."""
    try:
        doc = json.loads(payload)
    except (ValueError, RecursionError):
        return "failed"
    try:
        v = get_path(doc, want.path.parts)
    except KeyError:
        return False, None
    if want.kind == "stamp":  # fields.stamp_ns: integer parts, exact, in int64
        ns = int(v["sec"]) * 10**9 + int(v["nanosec"])
        return (True, ns) if -(2**63) <= ns < 2**63 else (False, None)
    if v is None:
        return (want.kind == "float"), float("nan")
    if isinstance(v, (bool, str, list, dict)):
        return "not numeric"
    try:
        v = int(v) if want.kind == "int" else float(v)
    except (OverflowError, ValueError):
        return False, None
    return True, v


def _chunk(payloads: list[bytes], rng: random.Random, touching: bool = False):
    """Payloads laid out as in a chunk: record-like bytes between them (digits, points,
    e's included, so that number runs could cross a payload edge)."""
    parts, starts = [], []
    pos = 0
    for p in payloads:
        gap = b"" if touching else bytes(rng.choice(b"0123456789.eE-x\x05\x00") for _ in range(31))
        parts.append(gap)
        pos += len(gap)
        starts.append(pos)
        parts.append(p)
        pos += len(p)
    buf = b"".join(parts)
    starts = np.array(starts, dtype=np.int64)
    return buf, starts, starts + np.array([len(p) for p in payloads])


def _check_json(payloads, decoded, wants=WANTS):
    for w in wants:
        for i, p in enumerate(payloads):
            ref = _reference_json(p, w)
            if ref == "failed":
                assert decoded.failed[i], p
                continue
            assert not decoded.failed[i], p
            if ref == "not numeric":
                continue  # the reader raises NotNumeric for the topic: checked below
            present, value = ref
            assert decoded.present[w][i] == present, (w.path.text, p)
            if present:
                got = decoded.values[w][i]
                if w.kind == "float":
                    assert struct.pack("<d", got) == struct.pack("<d", value), (w.path.text, p)
                else:
                    assert got == value, (w.path.text, p)


def _count_calls(monkeypatch, cls, name: str) -> list[int]:
    """A one-element list counting the calls of ``cls.name`` from now on."""
    calls = [0]
    orig = getattr(cls, name)

    def counted(self, *args):
        calls[0] += 1
        return orig(self, *args)

    monkeypatch.setattr(cls, name, counted)
    return calls


@pytest.mark.parametrize("seed", [7, 20])
def test_json_bulk_decoding_is_what_json_loads_gives(seed):
    rng = random.Random(seed)
    payloads = [_message(rng, i) for i in range(3000)]
    payloads = [p for p in payloads if b'"valve":true' not in p and b'"valve":"n/a"' not in p]
    payloads = [p for p in payloads if b'"valve":[1]' not in p]
    dec = JsonFields(WANTS)
    buf, starts, stops = _chunk(payloads, rng)
    # Several chunks: templates made in one are used in the next.
    cut = [0, 700, 1500, len(payloads)]
    for a, b in itertools.pairwise(cut):
        d = dec.decode(buf, starts[a:b], stops[a:b])
        _check_json(payloads[a:b], d)
    assert 1 <= len(dec.templates)
    # Payloads that touch (no record bytes between them), in a shuffled order.
    sub = payloads[:400]
    buf, starts, stops = _chunk(sub, rng, touching=True)
    order = np.array(rng.sample(range(len(sub)), len(sub)))
    d = JsonFields(WANTS).decode(buf, starts[order], stops[order])
    _check_json([sub[k] for k in order], d)


def test_json_non_numeric_field_is_named():
    from forcetune.logs.payload.fields import NotNumeric

    rng = random.Random(3)
    payloads = [_message(rng, i) for i in range(50)]
    payloads[20] = payloads[20].replace(b'"dp_raw":', b'"dp_raw":"x","was":')
    buf, starts, stops = _chunk(payloads, rng)
    with pytest.raises(NotNumeric, match="dp_raw"):
        JsonFields(WANTS).decode(buf, starts, stops)


# -- protobuf --------------------------------------------------------------------------


def _proto_schema():
    from google.protobuf import descriptor_pb2, descriptor_pool
    from google.protobuf.message_factory import GetMessageClass

    F = descriptor_pb2.FieldDescriptorProto
    f = descriptor_pb2.FileDescriptorProto(name="t/all.proto", package="t", syntax="proto3")
    stamp = f.message_type.add(name="Stamp")
    stamp.field.add(name="seconds", number=1, type=F.TYPE_INT64, label=F.LABEL_OPTIONAL)
    stamp.field.add(name="nanos", number=2, type=F.TYPE_INT32, label=F.LABEL_OPTIONAL)
    m = f.message_type.add(name="All")
    scalars = [
        ("d", F.TYPE_DOUBLE), ("f", F.TYPE_FLOAT), ("i32", F.TYPE_INT32),
        ("i64", F.TYPE_INT64), ("u32", F.TYPE_UINT32), ("u64", F.TYPE_UINT64),
        ("s32", F.TYPE_SINT32), ("s64", F.TYPE_SINT64), ("fx32", F.TYPE_FIXED32),
        ("fx64", F.TYPE_FIXED64), ("sf32", F.TYPE_SFIXED32), ("sf64", F.TYPE_SFIXED64),
    ]  # fmt: skip
    for k, (name, typ) in enumerate(scalars, start=1):
        m.field.add(name=name, number=k, type=typ, label=F.LABEL_OPTIONAL)
    m.field.add(name="packed", number=20, type=F.TYPE_DOUBLE, label=F.LABEL_REPEATED)
    loose = m.field.add(name="loose", number=21, type=F.TYPE_INT32, label=F.LABEL_REPEATED)
    loose.options.packed = False
    m.field.add(name="text", number=22, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    m.field.add(
        name="stamp", number=23, type=F.TYPE_MESSAGE, type_name=".t.Stamp", label=F.LABEL_OPTIONAL
    )
    pool = descriptor_pool.DescriptorPool()
    pool.Add(f)
    fds = descriptor_pb2.FileDescriptorSet(file=[f])
    return GetMessageClass(pool.FindMessageTypeByName("t.All")), fds.SerializeToString(), scalars


def test_protobuf_bulk_decoding_is_what_google_protobuf_gives(monkeypatch):
    from forcetune.logs.payload.protobuf_fields import ProtobufFields

    cls, fds, scalars = _proto_schema()
    rng = np.random.default_rng(5)
    limits = {
        "i32": 2**31, "i64": 2**63, "u32": 2**32, "u64": 2**64, "s32": 2**31,
        "s64": 2**63, "fx32": 2**32, "fx64": 2**64, "sf32": 2**31, "sf64": 2**63,
    }  # fmt: skip
    payloads = []
    for i in range(2000):
        msg = cls()
        for name, _ in scalars:
            if rng.random() < 0.15:
                continue  # absent: the default (0)
            if name in ("d", "f"):
                v = float(np.frombuffer(rng.bytes(8), np.float64)[0])
                if not np.isfinite(v):
                    v = -0.0
                setattr(msg, name, float(np.float32(v)) if name == "f" and abs(v) < 3e38 else v)
                if name == "f" and abs(v) >= 3e38:
                    msg.f = 1.5
            else:  # any bit length: 1- to 10-byte varints
                lim = limits[name]
                v = random.Random(i * 31 + len(name)).getrandbits(int(rng.integers(0, 65)))
                if not name.startswith(("u", "fx")) and rng.random() < 0.5:
                    v = -v
                setattr(msg, name, max(-lim, min(lim - 1, v)))
        msg.packed.extend(rng.standard_normal(int(rng.integers(0, 4))).tolist())
        msg.loose.extend(rng.integers(-(2**31), 2**31, int(rng.integers(0, 4))).tolist())
        msg.text = "x" * int(rng.integers(0, 3))
        if rng.random() < 0.9:
            msg.stamp.seconds = 1_700_000_000 + i
            msg.stamp.nanos = int(rng.integers(0, 10**9))
        data = msg.SerializeToString()
        if rng.random() < 0.05:  # a merge: scalars last-wins, repeated appended
            other = cls(d=2.5, i32=-7, loose=[5])
            data += other.SerializeToString()
        if rng.random() < 0.03:  # an unknown field (number 99, varint)
            data = b"\x98\x06\x2a" + data
        payloads.append(data)
    payloads.append(b"\x0b\x0c")  # not a message: the reference fails too
    wants = [Want(FieldPath.parse(n)) for n, _ in scalars]
    wants += [Want(FieldPath.parse(n), "int") for n, _ in scalars if n not in ("d", "f")]
    wants += [Want(FieldPath.parse(p)) for p in ("packed[0]", "packed[2]", "loose[1]")]
    wants += [Want(FieldPath.parse("stamp"), "stamp"), Want(FieldPath.parse("stamp.nanos"))]
    dec = ProtobufFields("t.All", fds, wants)
    slow = _count_calls(monkeypatch, ProtobufFields, "_one")
    buf, starts, stops = _chunk(payloads, random.Random(2))
    d = dec.decode(buf, starts, stops)
    assert slow == [1]  # only the payload that is not a message left the bulk path
    _check_protobuf(cls, payloads, wants, d)


def _check_protobuf(cls, payloads, wants, d):
    for i, p in enumerate(payloads):
        try:
            ref = cls.FromString(p)
        except Exception:
            assert d.failed[i]
            continue
        assert not d.failed[i]
        for w in wants:
            parts = w.path.parts
            if w.kind == "stamp":  # an absent message is its default, as protobuf has it
                present, value = True, ref.stamp.seconds * 10**9 + ref.stamp.nanos
            else:
                container = getattr(ref, parts[0])
                if len(parts) > 1 and isinstance(parts[1], int):
                    present = parts[1] < len(container)
                    value = container[parts[1]] if present else None
                else:
                    present, value = True, get_path(ref, parts, getattr)
                if w.kind == "int" and present and not -(2**63) <= value < 2**63:
                    present = False  # not an int64: the sample lacks the field
            assert d.present[w][i] == present, (w.path.text, i)
            if present:
                got = d.values[w][i]
                if w.kind == "float":
                    assert struct.pack("<d", got) == struct.pack("<d", float(value)), w.path.text
                else:
                    assert got == int(value), (w.path.text, i)


def _json_decode(payloads: list[bytes], wants: list[Want]):
    buf, starts, stops = _chunk(payloads, random.Random(0))
    return JsonFields(wants).decode(buf, starts, stops)


def test_json_regular_messages_never_leave_the_bulk_path(monkeypatch):
    rng = random.Random(3)
    payloads = []
    for i in range(500):
        t = 1_700_000_000 * 10**9 + i * 500_000
        payloads.append(
            f'{{"header":{{"stamp":{{"sec":{t // 10**9},"nanosec":{t % 10**9}}}}},'
            f'"position":[{rng.gauss(0, 1e-3)!r},{rng.uniform(-1, 1):.6e}],'
            f'"load":{{"force":{rng.gauss(0, 100)!r}}},"dp_raw":{rng.randint(-9, 9)}}}'.encode()
        )
    wants = [
        Want(FieldPath.parse("position[0]")),
        Want(FieldPath.parse("position[1]")),
        Want(FieldPath.parse("load.force")),
        Want(FieldPath.parse("dp_raw"), "int"),
        Want(FieldPath.parse("header.stamp"), "stamp"),
    ]
    slow = _count_calls(monkeypatch, JsonFields, "_one")
    d = _json_decode(payloads, wants)
    assert slow == [0]
    _check_json(payloads, d, wants)


@pytest.mark.parametrize(
    "payloads",
    [
        # a key given twice (json.loads keeps the last): never matched by position
        [b'{"a":null,"b":1,"a":1}']
        + [b'{"a":null,"b":%d,"a":%d}' % (i, 1000 + i) for i in range(1, 40)],
        # a long string in the template, short ones after it, at the end of the chunk
        [b'{"a":%d,"s":"ramping up hydraulic pump, wait for it"}' % i for i in range(30)]
        + [b'{"a":%d,"s":"ok"}' % i for i in range(30, 60)],
        # the first message cannot be a template (not JSON); the next ones can
        [b'{"a":01}'] + [b'{"a":%d,"b":2}' % i for i in range(1, 40)],
        # numbers nobody reads that are not JSON: json.loads refuses the message
        [b'{"a":1,"c":2}']
        + [
            b'{"a":%d,"c":%s}' % (i, x)
            for i, x in enumerate([b"01", b"1.2.3", b"-", b"1e5e5", b"7"])
        ],
        # null in an integer field: the sample lacks it (as json.loads + int() has it)
        [b'{"a":null,"b":1}'] + [b'{"a":%d,"b":1}' % i for i in range(1, 20)],
        # nested deeper than json.loads can go
        [b'{"a":1,"b":2}', b'{"a":2,"b":' + b"[" * 100_000 + b"]" * 100_000 + b"}"],
    ],
    ids=[
        "duplicate-key",
        "short-string-last",
        "untemplatable-first",
        "invalid-unread",
        "null-int",
        "deep",
    ],
)
def test_json_irregular_messages_are_what_json_loads_gives(payloads):
    wants = [
        Want(FieldPath.parse("a")),
        Want(FieldPath.parse("b")),
        Want(FieldPath.parse("a"), "int"),
    ]
    _check_json(payloads, _json_decode(payloads, wants), wants)


def test_json_stamp_beyond_int64_is_missing_not_wrapped():
    payloads = [b'{"h":{"sec":1,"nanosec":2}}'] + [
        b'{"h":{"sec":%d,"nanosec":%d}}' % (s, s * 10**9)
        for s in (8_999_999_999, -8_999_999_999, 3)
    ]
    d = _json_decode(payloads, [w := Want(FieldPath.parse("h"), "stamp")])
    assert d.present[w].tolist() == [True, False, False, True]
    assert d.values[w][[0, 3]].tolist() == [1_000_000_002, 6_000_000_000]


def _varint(v: int) -> bytes:
    out = bytearray()
    while True:
        out.append((v & 0x7F) | (0x80 if v > 0x7F else 0))
        v >>= 7
        if not v:
            return bytes(out)


def test_protobuf_malformed_and_oversized_fields_are_what_google_protobuf_gives():
    from forcetune.logs.payload.protobuf_fields import ProtobufFields

    cls, fds, scalars = _proto_schema()
    field = {name: k for k, (name, _) in enumerate(scalars, start=1)}
    big = _varint((1 << 40) + 5)  # a 32-bit field holding 41 bits: the low 32 count
    payloads = [
        bytes([field["u32"] << 3]) + big,
        bytes([field["s32"] << 3]) + big,
        bytes([field["i32"] << 3]) + big,
        bytes([field["u32"] << 3 | 2, 1, 5]),  # LEN on a singular field: unknown to protobuf
        bytes([field["u32"] << 3, 3, field["u32"] << 3 | 2, 1, 5]),
        b"\xaa\x01\x02\x01\xff\x01",  # loose: a packed varint running past its field
        b"\xaa\x01\x03\x01\x02\x03",  # loose: well-formed packed varints
    ]
    wants = [Want(FieldPath.parse(n)) for n in ("u32", "s32", "i32", "loose[1]")]
    wants += [Want(FieldPath.parse(n), "int") for n in ("u32", "s32", "i32")]
    buf, starts, stops = _chunk(payloads, random.Random(4))
    _check_protobuf(
        cls, payloads, wants, ProtobufFields("t.All", fds, wants).decode(buf, starts, stops)
    )


def test_cdr_message_that_cannot_be_a_template_fails_alone():
    from forcetune.logs.payload.cdr_fields import CdrFields

    w = Want(FieldPath.parse("v"))
    good = b"\x00\x01\x00\x00" + struct.pack("<d", 1.5) + struct.pack("<I", 3) + b"ok\x00"
    bad = good[:12] + struct.pack("<I", 999) + good[16:]  # a string longer than the message
    buf, starts, stops = _chunk([bad, good, good], random.Random(1))
    d = CdrFields("t/msg/S", "float64 v\nstring s\n", [w]).decode(buf, starts, stops)
    assert d.failed.tolist() == [True, False, False]
    assert d.values[w][1:].tolist() == [1.5, 1.5]


def test_empty_chunk_is_read_past(tmp_path):
    from mcap.writer import Writer

    from forcetune.logs import open_log

    path = tmp_path / "a.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        cid = w.register_channel("/s", "json", w.register_schema("S", "jsonschema", b"{}"))
        for i in range(50):
            w.add_message(cid, log_time=10**9 + i * 10**6, data=b'{"v":%d}' % i, publish_time=0)
        w.finish()
    data = path.read_bytes()
    header_end = 8 + 9 + struct.unpack_from("<Q", data, 9)[0]
    body = struct.pack("<QQQI", 0, 0, 0, 0) + struct.pack("<I", 0) + struct.pack("<Q", 0)
    chunk = b"\x06" + struct.pack("<Q", len(body)) + body  # a Chunk with no records
    path.write_bytes(data[:header_end] + chunk + data[header_end:])
    cmap = {
        "format": "forcetune.channel_map/1",
        "time": {"source": "log_time"},
        "signals": {"f": {"topic": "/s", "field": "v", "unit": "N"}},
    }
    log = open_log(path, cmap)
    assert log.signals["f"].values.tolist() == list(range(50))
