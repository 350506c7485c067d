"""Bulk decoding of per-sample protobuf messages, schema from the file, no generated code.

The channel's schema is the serialized ``FileDescriptorSet`` MCAP stores with it; it is
parsed with ``google.protobuf.descriptor_pb2`` into a plan: for every wanted field path,
the field numbers to follow, the wire type and the scalar type of the leaf.  Payloads are
then decoded for all the messages of a chunk together: one loop step per field *position*
(a handful for a sample message), each step reading the tag and the value extent of every
message at once with numpy (:func:`forcetune.logs.payload.protowire.varints`); wanted values are
taken where their tag appears; wanted sub-messages (a header, a nested struct) are
decoded the same way on their byte ranges.  Protobuf semantics hold: fields in any
order, unknown fields skipped, an absent field is its default value, packed and unpacked
repeated fields, the last occurrence of a scalar wins.  A message the walk cannot take
(a repeated sub-message merge, groups, a malformed payload) is decoded by the
``protobuf`` package's dynamic message class -- the reference -- or, failing that,
reported as not decodable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from forcetune.logs.channel_map import STAMP_FIELDS, FieldPath, format_path
from forcetune.logs.payload.fields import (
    Decoded,
    NoSuchField,
    NotNumeric,
    Want,
    empty,
    get_path,
    sum_overflowed,
)
from forcetune.logs.payload.protowire import I32, I64, LEN, VARINT, varints

# FieldDescriptorProto.Type
_T = {
    1: ("double", I64, "<f8"),
    2: ("float", I32, "<f4"),
    3: ("int64", VARINT, "int"),
    4: ("uint64", VARINT, "uint"),
    5: ("int32", VARINT, "int"),
    6: ("fixed64", I64, "<u8"),
    7: ("fixed32", I32, "<u4"),
    13: ("uint32", VARINT, "uint"),
    15: ("sfixed32", I32, "<i4"),
    16: ("sfixed64", I64, "<i8"),
    17: ("sint32", VARINT, "zigzag"),
    18: ("sint64", VARINT, "zigzag"),
}
_NOT_NUMERIC = {8: "a boolean", 9: "a string", 12: "bytes", 14: "an enum", 10: "a group"}
_MESSAGE = 11
_REPEATED = 3
_SIZE = {I64: 8, I32: 4}


class SchemaError(ValueError):
    """A schema that is not a FileDescriptorSet holding the channel's message."""


@dataclass
class _Leaf:
    key: tuple  # (want, part) part: None, "sec", "nsec"
    ptype: int
    index: int | None  # element of a repeated field
    packed_ok: bool
    default: float


@dataclass
class _Node:
    """Wanted fields of one message type, by field number."""

    leaves: dict[int, list[_Leaf]] = field(default_factory=dict)
    children: dict[int, _Node] = field(default_factory=dict)


def _parse_set(data: bytes):
    from google.protobuf import descriptor_pb2

    fds = descriptor_pb2.FileDescriptorSet()
    try:
        fds.ParseFromString(bytes(data))
    except Exception as exc:  # DecodeError
        raise SchemaError(f"the schema is not a protobuf FileDescriptorSet ({exc})") from None
    types = {}

    def add(prefix, msgs):
        for m in msgs:
            name = f"{prefix}.{m.name}" if prefix else m.name
            types[name] = m
            add(name, m.nested_type)

    for f in fds.file:
        add(f.package, f.message_type)
    return fds, types


def numeric_paths(types: dict, root: str, depth: int = 0) -> list[tuple[str, str, bool]]:
    """(path, type name, repeated) of every numeric field reachable from ``root``."""
    out = []
    if depth > 8 or root not in types:
        return out
    for f in types[root].field:
        rep = f.label == _REPEATED
        if f.type == _MESSAGE:
            for p, t, r in numeric_paths(types, f.type_name.lstrip("."), depth + 1):
                out.append((f"{f.name}.{p}", t, r or rep))
        elif f.type in _T:
            out.append((f.name, _T[f.type][0], rep))
    return out


def _occurrence(m: int, lf: _Leaf) -> list:
    """Where a leaf was found in each of ``m`` messages (position -1: nowhere)."""
    return [
        np.full(m, -1, np.int64),
        np.zeros(m, np.int64),
        np.zeros(m, np.int64),
        lf,
        np.zeros(m, np.uint64),
    ]


class ProtobufFields:
    """Decoder of one protobuf channel.

    Parameters
    ----------
    schema_name : str
        Fully qualified message name (the MCAP schema name).
    schema_data : bytes
        Serialized ``FileDescriptorSet``.
    wants : list of Want

    Raises
    ------
    SchemaError, NoSuchField, NotNumeric
    """

    def __init__(self, schema_name: str, schema_data: bytes, wants: list[Want]) -> None:
        self.fds, self.types = _parse_set(schema_data)
        self.root = schema_name
        if schema_name not in self.types:
            raise SchemaError(
                f"the schema's FileDescriptorSet has no message {schema_name!r}"
                f" (it has: {', '.join(sorted(self.types)) or 'none'})"
            )
        self.wants = list(wants)
        self.tree = _Node()
        self.stamp_parts: dict[Want, tuple[str, str]] = {}
        for w in self.wants:
            self._plan(w)
        self._cls = None

    def available(self) -> list[str]:
        return [p for p, _, _ in numeric_paths(self.types, self.root)]

    def _plan(self, w: Want) -> None:
        node, mtype = self.tree, self.types[self.root]
        parts = list(w.path.parts)
        i = 0
        while i < len(parts):
            name = parts[i]
            if isinstance(name, int):
                raise NoSuchField(w.path, self.available())
            fd = next((f for f in mtype.field if f.name == name), None)
            if fd is None:
                raise NoSuchField(w.path, self.available())
            index = None
            if i + 1 < len(parts) and isinstance(parts[i + 1], int):
                if fd.label != _REPEATED:
                    raise NoSuchField(w.path, self.available())
                index = parts[i + 1]
                i += 1
            elif fd.label == _REPEATED:
                raise NotNumeric(w.path, "a repeated field (give an index, like name[0])")
            last = i == len(parts) - 1
            if fd.type == _MESSAGE:
                if index is not None:
                    raise NotNumeric(w.path, "an element of a repeated message (not supported)")
                sub = self.types.get(fd.type_name.lstrip("."))
                if sub is None:
                    raise SchemaError(f"type {fd.type_name} is not in the FileDescriptorSet")
                if last:
                    if w.kind != "stamp":
                        raise NotNumeric(w.path, f"a message ({sub.name})")
                    names = {f.name: f for f in sub.field}
                    pair = next((p for p in STAMP_FIELDS if p[0] in names and p[1] in names), None)
                    if pair is None:
                        raise NotNumeric(
                            w.path, f"a message ({sub.name}) without sec + nanosec fields"
                        )
                    child = node.children.setdefault(fd.number, _Node())
                    for part, fname in zip(("sec", "nsec"), pair, strict=True):
                        f2 = names[fname]
                        if f2.type not in _T:
                            raise NotNumeric(
                                w.path.child(fname), _NOT_NUMERIC.get(f2.type, "not numeric")
                            )
                        child.leaves.setdefault(f2.number, []).append(
                            _Leaf((w, part), f2.type, None, True, 0.0)
                        )
                    return
                node, mtype = node.children.setdefault(fd.number, _Node()), sub
                i += 1
                continue
            if not last:
                raise NoSuchField(w.path, self.available())
            if fd.type not in _T:
                raise NotNumeric(w.path, _NOT_NUMERIC.get(fd.type, "not numeric"))
            if w.kind == "stamp":
                raise NotNumeric(w.path, "a number, not a sec + nanosec stamp (give its unit)")
            default = float(fd.default_value) if fd.default_value else 0.0
            node.leaves.setdefault(fd.number, []).append(
                _Leaf((w, None), fd.type, index, True, default)
            )
            return

    # -- bulk walk ---------------------------------------------------------------
    def _walk(self, raw, starts, stops, node: _Node, res: dict, fail: np.ndarray) -> None:
        m = starts.size
        wanted_leaf = dict(node.leaves)
        # per leaf: value position, wire type, length, the leaf, the varint value (read
        # on the way); per child: byte range
        for ls in wanted_leaf.values():
            for lf in ls:
                res[lf.key] = _occurrence(m, lf)
        child_rng = {
            f: [np.full(m, -1, np.int64), np.zeros(m, np.int64), np.zeros(m, np.int64)]
            for f in node.children
        }
        occ = {f: np.zeros(m, np.int64) for f in wanted_leaf}
        pos = starts.copy()
        active = np.flatnonzero(pos < stops)
        steps = 0
        while active.size:
            steps += 1
            if steps > 10_000:
                fail[active] = True
                break
            p = pos[active]
            tag, tl = varints(raw, p, 5)
            bad = tl == 0
            fnum = (tag >> np.uint64(3)).astype(np.int64)
            wt = (tag & np.uint64(7)).astype(np.int64)
            vs = p + tl
            nxt = np.zeros_like(p)
            is_v = wt == VARINT
            vval = np.zeros(p.size, dtype=np.uint64)
            if is_v.any():
                vval[is_v], vl = varints(raw, vs[is_v], 10)
                bad[is_v] |= vl == 0
                nxt[is_v] = vs[is_v] + vl
            is_8 = wt == I64
            nxt[is_8] = vs[is_8] + 8
            is_4 = wt == I32
            nxt[is_4] = vs[is_4] + 4
            is_l = wt == LEN
            dstart = vs.copy()
            dlen = np.zeros_like(p)
            if is_l.any():
                ln, ll = varints(raw, vs[is_l], 5)
                bad[is_l] |= ll == 0
                dstart[is_l] = vs[is_l] + ll
                dlen[is_l] = ln.astype(np.int64)
                nxt[is_l] = dstart[is_l] + dlen[is_l]
            bad |= ~(is_v | is_8 | is_4 | is_l)
            bad |= nxt > stops[active]
            for f, ls in wanted_leaf.items():
                sel = np.flatnonzero((fnum == f) & ~bad)
                if not sel.size:
                    continue
                rows = active[sel]
                o = occ[f][rows]
                occ[f][rows] += 1
                for lf in ls:
                    r = res[lf.key]
                    ewt = _T[lf.ptype][1]
                    if lf.index is None:  # a scalar: the last occurrence wins
                        r[0][rows] = np.where(wt[sel] == LEN, dstart[sel], vs[sel])
                        r[1][rows] = wt[sel]
                        r[2][rows] = dlen[sel]
                        r[4][rows] = vval[sel]
                    else:
                        packed = wt[sel] == LEN
                        # unpacked: the index-th occurrence; packed: inside the run (a
                        # field split over several packed runs goes to the reference)
                        fail[rows[packed & (o > 0)]] = True
                        hit = (~packed & (o == lf.index)) | packed
                        rr = rows[hit]
                        r[0][rr] = np.where(packed[hit], dstart[sel][hit], vs[sel][hit])
                        r[1][rr] = np.where(packed[hit], LEN, ewt)
                        r[2][rr] = dlen[sel][hit]
                        r[4][rr] = vval[sel][hit]
            for f in node.children:
                sel = np.flatnonzero((fnum == f) & (wt == LEN) & ~bad)
                if not sel.size:
                    continue
                rows = active[sel]
                c = child_rng[f]
                c[2][rows] += 1
                c[0][rows] = dstart[sel]
                c[1][rows] = dstart[sel] + dlen[sel]
            fail[active[bad]] = True
            pos[active] = nxt
            active = active[~bad & (nxt < stops[active])]
        for f, child in node.children.items():
            c = child_rng[f]
            fail |= c[2] > 1  # a repeated sub-message is merged: leave it to the reference
            have = np.flatnonzero(c[0] >= 0)
            sub: dict = {}
            subfail = np.zeros(have.size, bool)
            self._walk(raw, c[0][have], c[1][have], child, sub, subfail)
            fail[have[subfail]] = True
            for key, occurrence in sub.items():
                full = _occurrence(m, occurrence[3])
                for a, b in zip(full, occurrence, strict=True):
                    if isinstance(a, np.ndarray):
                        a[have] = b
                res[key] = full

    def _value(self, raw, r, fail) -> tuple[np.ndarray, np.ndarray]:
        vpos, vwt, vlen, lf, vval = r
        name, ewt, how = _T[lf.ptype]
        m = vpos.size
        out = np.full(m, lf.default, dtype=np.float64)
        ival = np.full(m, int(lf.default), dtype=np.int64)
        int_ok = np.ones(m, bool)  # the value fits in int64 (uint64 >= 2**63 does not)
        present = np.ones(m, bool)
        got = vpos >= 0
        if lf.index is not None:
            present = got.copy()
        packed = got & (vwt == LEN)
        if lf.index is None:  # LEN on a singular field: an unknown field to the reference
            fail |= packed
            packed = np.zeros(m, bool)
            present &= ~(got & (vwt == LEN))
        direct = got & ~packed
        bad_wt = direct & (vwt != ewt)
        fail |= bad_wt
        direct &= ~bad_wt
        pos = vpos.copy()
        if packed.any():
            k = lf.index or 0
            if ewt in _SIZE:
                sz = _SIZE[ewt]
                inside = packed & ((k + 1) * sz <= vlen)
                pos[packed] = vpos[packed] + k * sz
                present &= ~packed | inside
                direct |= inside
            else:
                end = vpos + vlen
                p = vpos[packed]
                okp = np.ones(p.size, bool)
                bad = np.zeros(p.size, bool)
                for _ in range(k):
                    _, ln = varints(raw, p, 10)
                    bad |= ln == 0
                    p = p + ln
                bad |= p > end[packed]  # an element runs past the field: malformed
                okp &= ~bad & (p < end[packed])
                pos[packed] = p
                idx = np.flatnonzero(packed)
                fail[idx[bad]] = True
                present[idx[~okp]] = False
                direct[idx[okp]] = True
        sel = np.flatnonzero(direct)
        if sel.size:
            if how == "int" or how == "uint" or how == "zigzag":
                unpacked = ~packed[sel]  # read by the walk already
                if unpacked.all():
                    v = vval[sel]
                else:
                    v, ln = varints(raw, pos[sel], 10)
                    # the element must end inside its packed field
                    past = ~unpacked & (pos[sel] + ln > vpos[sel] + vlen[sel])
                    fail[sel[(ln == 0) | past]] = True
                    v[unpacked] = vval[sel[unpacked]]
                if name in ("uint32", "sint32"):  # the reference keeps the low 32 bits
                    v = v & np.uint64(0xFFFFFFFF)
                if how == "int":
                    iv = v.view(np.int64)
                    if name == "int32":
                        iv = iv.astype(np.int32).astype(np.int64)
                    ival[sel] = iv
                    out[sel] = iv
                elif how == "uint":
                    ival[sel] = v.astype(np.int64)
                    int_ok[sel] = v < np.uint64(1 << 63)
                    out[sel] = v.astype(np.float64)
                else:
                    iv = (v >> np.uint64(1)).view(np.int64) ^ -(v & np.uint64(1)).view(np.int64)
                    ival[sel] = iv
                    out[sel] = iv
            else:
                size = np.dtype(how).itemsize
                # Inside the message (the walk checked): one row copy each.
                at = np.minimum(pos[sel], raw.size - size)
                v = np.lib.stride_tricks.sliding_window_view(raw, size)[at].view(how).reshape(-1)
                out[sel] = v
                ival[sel] = v.astype(np.int64) if how[1] != "f" else 0
                if how == "<u8":
                    int_ok[sel] = v < np.uint64(1 << 63)
        return out, ival, present, int_ok

    def decode(self, buf, starts: np.ndarray, stops: np.ndarray) -> Decoded:
        """Decode the messages ``buf[starts[i]:stops[i]]``."""
        m = int(starts.size)
        out = empty(self.wants, m)
        if m == 0:
            return out
        raw = np.frombuffer(buf, np.uint8)
        res: dict = {}
        fail = np.zeros(m, bool)
        self._walk(raw, starts.astype(np.int64), stops.astype(np.int64), self.tree, res, fail)
        for w in self.wants:
            if w.kind == "stamp":
                _, is_, ps, so = self._value(raw, res[(w, "sec")], fail)
                _, in_, pn, no = self._value(raw, res[(w, "nsec")], fail)
                sec_ns = is_ * 1_000_000_000
                total = sec_ns + in_
                out.values[w][:] = total
                # ns since the epoch must fit in int64 (seconds below 9e9: year 2255)
                fits = (np.abs(is_) < 9_000_000_000) & ~sum_overflowed(sec_ns, in_, total)
                out.present[w][:] = ps & pn & so & no & fits
            else:
                fv, iv, pv, io = self._value(raw, res[(w, None)], fail)
                out.values[w][:] = iv if w.kind == "int" else fv
                out.present[w][:] = pv & io if w.kind == "int" else pv
        for i in np.flatnonzero(fail).tolist():
            self._one(bytes(raw[starts[i] : stops[i]]), out, i)
        return out

    def _message_class(self):
        if self._cls is None:
            from google.protobuf import descriptor_pool
            from google.protobuf.message_factory import GetMessageClass

            pool = descriptor_pool.DescriptorPool()
            pending = list(self.fds.file)
            for _ in range(len(pending) + 1):  # add files after their dependencies
                left = []
                for f in pending:
                    try:
                        pool.Add(f)
                    except Exception:  # a dependency is not in the pool yet
                        left.append(f)
                pending = left
                if not pending:
                    break
            self._cls = GetMessageClass(pool.FindMessageTypeByName(self.root))
        return self._cls

    def _one(self, payload: bytes, out: Decoded, i: int) -> None:
        """The reference decoder, for a message the bulk walk left."""
        try:
            msg = self._message_class()()
            msg.ParseFromString(payload)
        except Exception:
            out.failed[i] = True
            return
        for w in self.wants:
            try:
                if w.kind == "stamp":
                    v = get_path(msg, w.path.parts, getattr)
                    a, b = self.stamp_parts.get(w) or next(
                        p for p in STAMP_FIELDS if hasattr(v, p[0]) and hasattr(v, p[1])
                    )
                    sec = int(getattr(v, a))
                    if abs(sec) >= 9_000_000_000:
                        raise OverflowError
                    out.values[w][i] = sec * 1_000_000_000 + int(getattr(v, b))
                else:
                    v = get_path(msg, w.path.parts, getattr)
                    out.values[w][i] = int(v) if w.kind == "int" else float(v)
                out.present[w][i] = True
            except (KeyError, AttributeError, StopIteration, TypeError, ValueError, OverflowError):
                out.present[w][i] = False
        out.failed[i] = False


__all__ = ["FieldPath", "ProtobufFields", "SchemaError", "format_path", "numeric_paths"]
