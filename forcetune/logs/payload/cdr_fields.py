"""Bulk decoding of per-sample ROS 2 (CDR) messages, msgdef parsed by ``mcap-ros2-support``.

The schema (a ``ros2msg`` definition with its dependencies) is parsed by the
``mcap_ros2`` package's own parser, the one its reference decoder uses.  A CDR message
has no tags: where each field lies depends only on the definition, the alignment rules
and the lengths of the strings and sequences before it.  So the layout of one message
(its *template*) is found by walking it once with ``mcap_ros2``'s ``CdrReader`` (same
alignment code as the reference), recording the offset of every numeric field and of
every length prefix.  Every other message of the chunk with the same size, the same
encapsulation header and the same length prefixes has the same layout, and the wanted
fields of all of them are read with one numpy view each (a structured dtype over the
payload rows).  Messages with another layout (a different ``frame_id`` length, a
variable array of another size) get their own template, up to :data:`MAX_TEMPLATES`;
beyond that they go through the reference decoder, one by one.
"""

from __future__ import annotations

import threading

import numpy as np

from forcetune.logs.channel_map import STAMP_FIELDS, FieldPath, format_path
from forcetune.logs.payload.fields import (
    Decoded,
    NoSuchField,
    NotNumeric,
    Want,
    empty,
    get_path,
    templates_in_turn,
)

MAX_TEMPLATES = 8

_NUMERIC = {
    "float64": ("f8", 8),
    "float32": ("f4", 4),
    "int8": ("i1", 1),
    "uint8": ("u1", 1),
    "byte": ("u1", 1),
    "char": ("i1", 1),
    "int16": ("i2", 2),
    "uint16": ("u2", 2),
    "int32": ("i4", 4),
    "uint32": ("u4", 4),
    "int64": ("i8", 8),
    "uint64": ("u8", 8),
}


class SchemaError(ValueError):
    """A schema the ROS 2 msgdef parser cannot take."""


def parse_msgdefs(name: str, text: str) -> dict:
    """Message specifications of a concatenated ``ros2msg`` schema, by name (with and
    without ``/msg/``), parsed by ``mcap_ros2``."""
    from mcap_ros2._dynamic import TimeDefinition, _for_each_msgdef

    defs = {
        "builtin_interfaces/Time": TimeDefinition,
        "builtin_interfaces/Duration": TimeDefinition,
    }

    def keep(full, short, spec):
        defs[full] = spec
        defs[short] = spec

    try:
        _for_each_msgdef(name, text, keep)
    except Exception as exc:
        raise SchemaError(f"the ros2msg schema {name!r} does not parse ({exc})") from None
    return defs


def _spec_of(defs, ftype):
    spec = defs.get(f"{ftype.pkg_name}/{ftype.type}")
    if spec is None:
        raise SchemaError(f"no definition of {ftype.pkg_name}/{ftype.type} in the schema")
    return spec


def numeric_paths(defs: dict, root: str, depth: int = 0) -> list[str]:
    """Field paths of every numeric field (arrays as ``name[]``)."""
    spec = defs.get(root) or defs.get("/".join(root.split("/")[::2]))
    out = []
    if spec is None or depth > 8:
        return out
    for f in spec.fields:
        t = f.type
        suffix = "[]" if t.is_array else ""
        if not t.is_primitive_type():
            for p in numeric_paths(defs, f"{t.pkg_name}/{t.type}", depth + 1):
                out.append(f"{f.name}{suffix}.{p}")
        elif t.type in _NUMERIC:
            out.append(f"{f.name}{suffix}")
    return out


def walk_layout(defs: dict, root: str, payload: bytes):
    """Walk one message; return (leaves, prefixes, end).

    leaves : dict of path parts -> (offset, numpy type code)
    prefixes : list of (offset, value) of the uint32 length prefixes (strings, sequences)
    end : bytes consumed
    """
    from mcap_ros2._cdr import CdrReader

    reader = CdrReader(payload)
    leaves: dict[tuple, tuple[int, str]] = {}
    prefixes: list[tuple[int, int]] = []

    def length() -> int:
        reader._align(4)
        at = reader.offset
        n = reader.uint32()
        if n > len(payload) - reader.offset:  # cannot be: not this layout, or damaged
            raise ValueError(f"a length prefix of {n} at byte {at} runs past the message")
        prefixes.append((at, n))
        return n

    def walk(spec, prefix: tuple) -> None:
        if not spec.fields:
            reader.uint8()
        for f in spec.fields:
            t = f.type
            here = (*prefix, f.name)
            if not t.is_primitive_type():
                sub = _spec_of(defs, t)
                if t.is_array:
                    n = (
                        t.array_size
                        if t.is_fixed_size_array() and t.array_size is not None
                        else length()
                    )
                    for i in range(n):
                        walk(sub, (*here, i))
                else:
                    walk(sub, here)
                continue
            if t.type in ("string", "wstring"):  # uint32 length (with the NUL), bytes
                n = 1
                if t.is_array:
                    n = t.array_size if t.is_fixed_size_array() else length()
                for _ in range(n):
                    k = length()  # (not `offset += length()`: that adds to the old offset)
                    reader.offset += k
                continue
            if t.type == "bool":
                n = 1
                if t.is_array:
                    n = t.array_size if t.is_fixed_size_array() else length()
                reader.offset += n
                continue
            code, size = _NUMERIC[t.type]
            if t.is_array:
                n = (
                    t.array_size
                    if t.is_fixed_size_array() and t.array_size is not None
                    else length()
                )
                for i in range(n):
                    if size > 1:
                        reader._align(size)
                    leaves[(*here, i)] = (reader.offset, code)
                    reader.offset += size
            else:
                if size > 1:
                    reader._align(size)
                leaves[here] = (reader.offset, code)
                reader.offset += size

    walk(defs[root], ())
    if reader.offset > len(payload):
        raise ValueError("message shorter than its definition")
    return leaves, prefixes, reader.offset


class _Template:
    def __init__(self, size: int, header: bytes, prefixes, columns) -> None:
        self.size = size
        self.header = np.frombuffer(header, np.uint8)
        self.prefixes = prefixes
        self.columns = columns  # want -> (offset, code) or ((off, code), (off, code)) or None


class CdrFields:
    """Decoder of one ROS 2 CDR channel.

    Parameters
    ----------
    schema_name : str
        The ``ros2msg`` schema name (``pkg/msg/Type``).
    schema_text : str
        Its definition, dependencies concatenated.
    wants : list of Want

    Raises
    ------
    SchemaError, NoSuchField, NotNumeric
    """

    def __init__(self, schema_name: str, schema_text: str, wants: list[Want]) -> None:
        self.defs = parse_msgdefs(schema_name, schema_text)
        self.root = schema_name
        if schema_name not in self.defs:
            raise SchemaError(f"the ros2msg schema does not define {schema_name!r}")
        self.wants = list(wants)
        self.templates: list[_Template] = []
        self._lock = threading.Lock()
        for w in self.wants:
            self._check(w)
        self._decoder = None

    def available(self) -> list[str]:
        return numeric_paths(self.defs, self.root)

    def _check(self, w: Want) -> None:
        """Resolve ``w`` against the definition (types only; offsets come per template)."""
        spec = self.defs[self.root]
        parts = list(w.path.parts)
        i = 0
        while i < len(parts):
            name = parts[i]
            f = (
                next((f for f in spec.fields if f.name == name), None)
                if isinstance(name, str)
                else None
            )
            if f is None:
                raise NoSuchField(w.path, self.available())
            t = f.type
            if t.is_array:
                if i + 1 >= len(parts) or not isinstance(parts[i + 1], int):
                    raise NotNumeric(w.path, "an array (give an index, like name[0])")
                i += 1
            last = i == len(parts) - 1
            if not t.is_primitive_type():
                sub = _spec_of(self.defs, t)
                if last:
                    names = {g.name for g in sub.fields}
                    if w.kind == "stamp" and any(
                        a in names and b in names for a, b in STAMP_FIELDS
                    ):
                        return
                    raise NotNumeric(w.path, f"a message ({t.pkg_name}/{t.type})")
                spec = sub
                i += 1
                continue
            if not last:
                raise NoSuchField(w.path, self.available())
            if t.type not in _NUMERIC:
                raise NotNumeric(w.path, f"a {t.type}")
            if w.kind == "stamp":
                raise NotNumeric(w.path, "a number, not a sec + nanosec stamp (give its unit)")
            return

    def _template(self, payload: bytes):
        try:
            leaves, prefixes, _ = walk_layout(self.defs, self.root, payload)
        except Exception:
            return None
        cols = {}
        for w in self.wants:
            p = w.path.parts
            if w.kind == "stamp":
                pair = next(
                    ((a, b) for a, b in STAMP_FIELDS if (*p, a) in leaves and (*p, b) in leaves),
                    None,
                )
                cols[w] = None if pair is None else (leaves[(*p, pair[0])], leaves[(*p, pair[1])])
            else:
                cols[w] = leaves.get(p)  # None: an index past a sequence's end
        return _Template(len(payload), payload[:4], prefixes, cols)

    def decode(self, buf, starts: np.ndarray, stops: np.ndarray) -> Decoded:
        """Decode the messages ``buf[starts[i]:stops[i]]``."""
        m = int(starts.size)
        out = empty(self.wants, m)
        if m == 0:
            return out
        raw = np.frombuffer(buf, np.uint8)
        size = (stops - starts).astype(np.int64)
        todo = size >= 4
        out.failed |= ~todo

        def make(i: int):
            return self._template(bytes(raw[starts[i] : stops[i]]))

        for t in templates_in_turn(
            self.templates, self._lock, MAX_TEMPLATES, todo, out.failed, make
        ):
            cand = np.flatnonzero(todo & (size == t.size))
            if not cand.size:
                continue
            rows = (
                np.lib.stride_tricks.sliding_window_view(raw, t.size)[starts[cand]]
                if raw.size >= t.size
                else None
            )
            if rows is None:
                continue
            ok = (rows[:, :4] == t.header).all(1)
            for off, n in t.prefixes:
                ok &= (
                    rows[:, off : off + 4]
                    .copy()
                    .view("<u4" if t.header[1] & 1 else ">u4")
                    .reshape(-1)
                    == n
                )
            match = cand[ok]
            if not match.size:
                continue
            todo[match] = False
            rows = rows[ok]
            end = "<" if t.header[1] & 1 else ">"
            for w, col in t.columns.items():
                if col is None:
                    continue
                if w.kind == "stamp":
                    (o1, c1), (o2, c2) = col
                    sec = rows[:, o1 : o1 + np.dtype(c1).itemsize].copy().view(end + c1).reshape(-1)
                    nsec = (
                        rows[:, o2 : o2 + np.dtype(c2).itemsize].copy().view(end + c2).reshape(-1)
                    )
                    out.values[w][match] = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(
                        np.int64
                    )
                else:
                    off, code = col
                    n = np.dtype(code).itemsize
                    v = rows[:, off : off + n].copy().view(end + code).reshape(-1)
                    out.values[w][match] = (
                        v.astype(np.int64) if w.kind == "int" else v.astype(np.float64)
                    )
                out.present[w][match] = True
        for i in np.flatnonzero(todo).tolist():
            self._one(bytes(raw[starts[i] : stops[i]]), out, i)
        return out

    def _one(self, payload: bytes, out: Decoded, i: int) -> None:
        """The reference decoder (``mcap_ros2``), for a layout no template covers."""
        if self._decoder is None:
            from mcap_ros2._dynamic import _make_read_message

            self._decoder = _make_read_message(self.root, self.defs)
        try:
            msg = self._decoder(payload)
        except Exception:
            out.failed[i] = True
            return
        for w in self.wants:
            try:
                v = get_path(msg, w.path.parts, getattr)
                if w.kind == "stamp":
                    a, b = next(p for p in STAMP_FIELDS if hasattr(v, p[0]) and hasattr(v, p[1]))
                    out.values[w][i] = int(getattr(v, a)) * 1_000_000_000 + int(getattr(v, b))
                else:
                    out.values[w][i] = int(v) if w.kind == "int" else float(v)
                out.present[w][i] = True
            except (KeyError, AttributeError, StopIteration, TypeError, ValueError):
                pass


__all__ = ["CdrFields", "FieldPath", "SchemaError", "format_path", "numeric_paths", "walk_layout"]
