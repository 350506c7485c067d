"""Bulk decoding of per-sample JSON messages: the fields a channel map needs, as arrays.

``json.loads`` builds a dict (and a dozen objects) per message, which is what makes
reading a million JSON samples slow (about 7 us a message here, even called once per
chunk on all its messages).  Logger output is regular: every message of a topic has the
same keys in the same order, only the numbers change.  So, for all the messages of a
chunk at once (numpy over the bytes):

1. *Number runs*: every maximal run of the bytes ``0-9 . e E + -`` is found (a few
   comparisons and one ``nonzero`` over the chunk).  The numbers of a message are
   such runs; so are bits of its keys and strings (the ``e`` of ``"header"``).
2. A *template* is made from one message: ``json.loads`` gives its numeric leaves in
   document order, and a small lexer over the same bytes says which runs are those
   numbers (the others lie in strings, or are the ``-`` of ``-Infinity``) -- so the
   template knows the field path of its number ``j``.  It keeps the text around the
   numbers: before the first, between consecutive ones, after the last.
3. A message with as many runs and, around its numbers, the template's text at the
   same places (same lengths, same bytes) is the template with other numbers: its
   number ``j`` is the same field.  No quote or escape needs tracking: whatever the
   strings hold is part of the text that must be identical.  The wanted numbers are
   converted in bulk, exactly and with the JSON grammar
   (:func:`forcetune.logs.payload.numbers.parse_tokens`); a run that is not a JSON number
   sends its message to the slow path.
4. Messages that match no template (up to :data:`MAX_TEMPLATES` are made) are decoded
   one by one with ``json.loads`` -- the safe fallback, e.g. for a changed key order,
   another string length, a number that is not JSON, a payload that is not UTF-8.

The values are what ``json.loads`` gives, bit for bit (``NaN``/``Infinity`` literals
included; an integer token is an integer, so ``-0`` is ``0.0``).
"""

from __future__ import annotations

import json
import re
import threading

import numpy as np

from forcetune.logs.channel_map import STAMP_FIELDS, FieldPath, format_path
from forcetune.logs.payload.fields import (
    Decoded,
    NoSuchField,
    NotNumeric,
    Want,
    describe_value,
    empty,
    get_path,
    numeric_leaves,
    stamp_ns,
    sum_overflowed,
    templates_in_turn,
)
from forcetune.logs.payload.numbers import PAD_AFTER, PAD_BEFORE, parse_tokens, words_at

#: Templates kept per channel (distinct message shapes decoded in bulk).
MAX_TEMPLATES = 4
_SPACE = 32
#: Spaces around the copied span: room for the number parser's windows, 8-aligned.
_PAD = -(-max(PAD_BEFORE, PAD_AFTER, 1) // 8) * 8
#: What a JSON text is made of, for the one message a template is made from: strings,
#: literals, runs of number bytes (all numbers, as the text is valid JSON).
_LEXEME = re.compile(rb'"(?:[^"\\]|\\.)*"|true|false|null|-?Infinity|NaN|[-+0-9.eE]+', re.DOTALL)
#: Words of template text compared at once (arrays small enough to be reused, not
#: faulted in afresh; see numbers.BLOCK).
_BLOCK_WORDS = 16384
#: Stamps from seconds up to this many are kept in int64 ns.
_MAX_STAMP_S = 9_000_000_000
_CONSTANTS = {b"NaN": float("nan"), b"Infinity": float("inf"), b"-Infinity": float("-inf")}


class _Scratch(threading.local):
    """Byte-sized work arrays of one thread, kept from chunk to chunk: fresh ones would
    be faulted in page by page every time (glibc returns freed memory above a
    threshold to the system)."""

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, size: int, dtype) -> np.ndarray:
        a = self.arrays.get(name)
        if a is None or a.size < size:
            a = self.arrays[name] = np.empty(size + size // 4, dtype=dtype)
        return a[:size]


def number_runs(g: np.ndarray, scratch: _Scratch | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Start and end of every maximal run of number bytes in ``g``, which must begin and
    end with a byte that is not one."""
    scratch = scratch or _Scratch()
    x = np.subtract(g, np.uint8(48), out=scratch.get("x", g.size, np.uint8))
    num = np.less(x, 10, out=scratch.get("num", g.size, bool))  # digits
    tmp = scratch.get("tmp", g.size, bool)
    for c in b".-+":
        num |= np.equal(g, c, out=tmp)
    num |= np.equal(np.bitwise_or(g, np.uint8(32), out=x), 101, out=tmp)  # e, E
    edges = np.flatnonzero(np.not_equal(num[1:], num[:-1], out=tmp[1:]))
    edges += 1
    return edges[0::2], edges[1::2]


class _Template:
    """One message shape: the text around its numbers, and what each number is.

    Attributes
    ----------
    ntok : int
        Number runs in the message, those inside strings included.
    numbers : ndarray of int64
        Which of them are numbers (run indices, in order).
    segments : list of ndarray of uint8
        The text before the first number, between consecutive numbers, after the last
        (keys, punctuation, strings, literals: everything but the numbers).
    columns : dict of Want to column
        Run index of the value (or (sec, nsec) run indices for a stamp), ``("const",
        value)`` for a literal, ``"null"``, or None where the template lacks the field.
    unwanted : ndarray of int64
        The numbers no column reads: checked against the JSON grammar only.
    """

    def __init__(self, ntok, numbers, segments, columns) -> None:
        self.ntok = ntok
        self.numbers = numbers
        self.segments = segments
        self.columns = columns
        read = set()
        for col in columns.values():
            if isinstance(col, int):
                read.add(col)
            elif isinstance(col, tuple) and col[0] != "const":
                read.update(col)
        self.unwanted = np.array([j for j in numbers.tolist() if j not in read], dtype=np.int64)
        self.seg_len = np.array([x.size for x in segments], dtype=np.int64)[:, None]
        # The segments as little-endian words: segment, offset in it, value, the bytes
        # that count.
        seg, off, value, mask = [], [], [], []
        for j, text in enumerate(segments):
            n = -(-text.size // 8) * 8
            padded = np.zeros(n, np.uint8)
            padded[: text.size] = text
            valid = np.zeros(n, np.uint8)
            valid[: text.size] = 0xFF
            seg += [j] * (n // 8)
            off += range(0, n, 8)
            value.append(padded.view("<u8"))
            mask.append(valid.view("<u8"))
        self.word_seg = np.array(seg, dtype=np.int64)
        self.word_off = np.array(off, dtype=np.int64)[:, None]
        self.word_value = np.concatenate(value)[:, None]
        self.word_mask = np.concatenate(mask)[:, None]


def _resolve(doc, leaves_index: dict[tuple, int], want: Want):
    """Leaf index(es) of ``want`` in a template, "null", None (absent); raises NotNumeric."""
    parts = want.path.parts
    try:
        v = get_path(doc, parts)
    except KeyError:
        return None
    if want.kind == "stamp":
        if isinstance(v, dict):
            for s, ns in STAMP_FIELDS:
                if (*parts, s) in leaves_index and (*parts, ns) in leaves_index:
                    return (leaves_index[(*parts, s)], leaves_index[(*parts, ns)])
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            raise NotNumeric(want.path, "a number, not a sec + nanosec stamp (give its unit)")
        raise NotNumeric(want.path, f"{describe_value(v)} without sec + nanosec fields")
    if v is None:
        return "null"
    if parts in leaves_index:
        return leaves_index[parts]
    raise NotNumeric(want.path, describe_value(v))


class JsonFields:
    """Decoder of one JSON channel.

    Parameters
    ----------
    wants : list of Want
    """

    def __init__(self, wants: list[Want]) -> None:
        self.wants = list(wants)
        self.templates: list[_Template] = []
        self.seen: dict[str, None] = {}  # numeric field paths met, for error messages
        self.found: set[Want] = set()
        self._lock = threading.Lock()
        self._scratch = _Scratch()

    # -- one message, the slow and safe way ------------------------------------------
    def _one(self, payload: bytes, out: Decoded, i: int) -> None:
        try:
            doc = json.loads(payload)
        except (ValueError, UnicodeDecodeError, RecursionError):
            out.failed[i] = True
            return
        for parts, _ in numeric_leaves(doc):
            self.seen.setdefault(format_path(parts))
        for w in self.wants:
            try:
                v = get_path(doc, w.path.parts)
            except KeyError:
                continue
            if w.kind == "stamp":
                try:
                    if not isinstance(v, dict):
                        raise TypeError
                    ns = stamp_ns(v)
                except (KeyError, TypeError, ValueError):
                    raise NotNumeric(
                        w.path, f"{describe_value(v)} without sec + nanosec fields"
                    ) from None
                if not -(2**63) <= ns < 2**63:
                    continue  # not a time int64 ns can hold: the sample lacks its stamp
                out.values[w][i] = ns
            elif v is None:
                if w.kind != "float":
                    continue
                out.values[w][i] = np.nan
            elif isinstance(v, bool) or not isinstance(v, (int, float)):
                raise NotNumeric(w.path, describe_value(v))
            else:
                try:
                    out.values[w][i] = int(v) if w.kind == "int" else float(v)
                except (OverflowError, ValueError):  # beyond int64/float64, NaN as an int
                    continue
            out.present[w][i] = True
            self.found.add(w)

    def _template(self, payload: bytes, runs: list[tuple[int, int]]):
        """A template from one message (None if it cannot be one).

        ``runs`` are the message's number runs (offset, length).
        """
        if b"\x00" in payload or payload[:2] in (b"\xff\xfe", b"\xfe\xff"):
            return None  # json.loads would read UTF-16/32: not byte-aligned with the runs
        dup = False

        def pairs(kv):
            nonlocal dup
            d = dict(kv)
            dup |= len(d) != len(kv)
            return d

        try:
            doc = json.loads(payload, object_pairs_hook=pairs)
        except (ValueError, UnicodeDecodeError, RecursionError):
            return None
        if dup:
            return None  # a key given twice: json.loads keeps the last, out of text order
        leaves = numeric_leaves(doc)
        values = [
            mt
            for mt in _LEXEME.finditer(payload)
            if mt.group()[0] != 34 and mt.group() not in (b"true", b"false", b"null")
        ]
        if len(values) != len(leaves):  # e.g. a key given twice
            return None
        run_index = {off: j for j, (off, _) in enumerate(runs)}
        leaf_col: list[object] = []
        for mt, (_, v) in zip(values, leaves, strict=True):
            tok = mt.group()
            if tok in _CONSTANTS:
                leaf_col.append(("const", _CONSTANTS[tok]))
                continue
            j = run_index.get(mt.start())
            if j is None or runs[j][1] != len(tok) or json.loads(tok) != v:
                return None
            leaf_col.append(j)
        numbers = sorted({c for c in leaf_col if isinstance(c, int)})
        for parts, _ in leaves:
            self.seen.setdefault(format_path(parts))
        index = {parts: j for j, (parts, _) in enumerate(leaves)}
        columns: dict[Want, object] = {}
        for w in self.wants:
            col = _resolve(doc, index, w)
            if isinstance(col, tuple):  # a stamp: two integer runs, never a literal
                col = (leaf_col[col[0]], leaf_col[col[1]])
                if not all(isinstance(c, int) for c in col):
                    return None
            elif isinstance(col, int):
                col = leaf_col[col]
                if not isinstance(col, int) and w.kind != "float":
                    return None  # NaN in an integer field: the slow path says so
            columns[w] = col
        cuts = [0]
        for j in numbers:
            cuts += [runs[j][0], runs[j][0] + runs[j][1]]
        cuts.append(len(payload))
        segments = [
            np.frombuffer(payload[a:b], np.uint8)
            for a, b in zip(cuts[0::2], cuts[1::2], strict=True)
        ]
        return _Template(len(runs), np.array(numbers, dtype=np.int64), segments, columns)

    # -- many messages ---------------------------------------------------------------
    def decode(self, buf, starts: np.ndarray, stops: np.ndarray) -> Decoded:
        """Decode the messages ``buf[starts[i]:stops[i]]``.

        Raises
        ------
        NotNumeric
            A wanted field holds a string, a boolean, an object, ...
        """
        m = int(starts.size)
        out = empty(self.wants, m)
        if m == 0:
            return out
        src = np.frombuffer(buf, np.uint8)
        order = None
        if np.any(starts[1:] < starts[:-1]):
            order = np.argsort(starts, kind="stable")
            starts, stops = starts[order], stops[order]
        starts = starts.astype(np.int64)
        lens = (stops - starts).astype(np.int64)
        # A copy of the buffer span between spaces; the record bytes just before and
        # after each payload become spaces too, so that no run crosses a payload edge.
        lo, hi = int(starts[0]), int(stops.max())
        g = self._scratch.get("g", -(-(hi - lo + 2 * _PAD) // 8) * 8, np.uint8)
        g[:_PAD] = _SPACE
        g[_PAD : _PAD + hi - lo] = src[lo:hi]
        g[_PAD + hi - lo :] = _SPACE
        base = starts - lo + _PAD
        end = base + lens
        apart = base[1:] > end[:-1]
        g[base[np.r_[True, apart]] - 1] = _SPACE
        g[end[np.r_[apart, True]]] = _SPACE
        rs, re_ = number_runs(g, self._scratch)
        rl = re_ - rs
        k0 = np.searchsorted(rs, base)
        k1 = np.searchsorted(re_, end, side="right")
        ntok = k1 - k0
        # Where payloads touch, a run may cross from one into the next: slow path.
        bad = ntok < 0
        inner = (k0 > 0) & (k0 <= rs.size)
        bad[inner] |= re_[k0[inner] - 1] > base[inner]
        inner = k1 < rs.size
        bad[inner] |= rs[k1[inner]] < end[inner]
        ntok[bad] = -1

        todo = ~bad

        def make(i: int):
            a, b = int(k0[i]), int(k1[i])
            runs = list(zip((rs[a:b] - base[i]).tolist(), rl[a:b].tolist(), strict=True))
            return self._template(g[base[i] : end[i]].tobytes(), runs)

        for t in templates_in_turn(self.templates, self._lock, MAX_TEMPLATES, todo, bad, make):
            match = self._match(
                t, np.flatnonzero(todo & (ntok == t.ntok)), g, base, end, k0, rs, re_
            )
            if match.size:
                todo[match] = False
                self._fill(t, match, g, rs, rl, k0, out, bad)
        rest = np.flatnonzero(todo | bad)
        for i in rest.tolist():
            self._one(bytes(src[starts[i] : stops[i]]), out, i)
        if order is not None:  # back to the caller's order
            inv = np.empty_like(order)
            inv[order] = np.arange(order.size)
            out.values = {w: v[inv] for w, v in out.values.items()}
            out.present = {w: v[inv] for w, v in out.present.items()}
            out.failed = out.failed[inv]
        return out

    @staticmethod
    def _match(t: _Template, cand, g, base, end, k0, rs, re_) -> np.ndarray:
        """The messages among ``cand`` (as many number runs as the template) that are
        the template with other numbers: the same text at the same places around them."""
        if cand.size == 0:
            return cand
        at = k0[cand] + t.numbers[:, None]  # the number runs, (numbers, messages)
        n = t.numbers.size
        starts = np.empty((n + 1, cand.size), dtype=np.int64)
        stops = np.empty_like(starts)
        starts[0], starts[1:] = base[cand], re_[at]
        stops[:n], stops[n] = rs[at], end[cand]
        keep = (stops - starts == t.seg_len).all(axis=0)
        cand, starts = cand[keep], starts[:, keep]  # only these are read: within the message
        keep = keep[keep]
        if t.word_seg.size:  # the text, eight bytes at a time, a block of messages at once
            g_words = g.view("<u8")
            step = max(1, _BLOCK_WORDS // t.word_seg.size)
            for a in range(0, cand.size, step):
                pos = starts[t.word_seg, a : a + step] + t.word_off
                got = words_at(g_words, pos.reshape(-1), 1).reshape(pos.shape)
                keep[a : a + step] &= ((got & t.word_mask) == t.word_value).all(axis=0)
        return cand[keep]

    def _fill(self, t: _Template, match, g, rs, rl, k0, out: Decoded, bad) -> None:
        # All wanted runs of a kind are converted in one call (fewer, larger groups).
        jobs: dict[bool, list[tuple[Want, int, np.ndarray]]] = {False: [], True: []}
        r0 = k0[match]
        rows = slice(None) if match.size == out.failed.size else match  # all: no scatter
        for w, col in t.columns.items():
            if col is None:
                continue
            self.found.add(w)
            if col == "null":
                if w.kind == "float":
                    out.values[w][rows] = np.nan
                out.present[w][rows] = w.kind == "float"
            elif isinstance(col, tuple) and col[0] == "const":
                out.values[w][rows] = col[1]
                out.present[w][rows] = True
            elif isinstance(col, tuple):
                jobs[True].append((w, 0, r0 + col[0]))
                jobs[True].append((w, 1, r0 + col[1]))
            else:
                jobs[w.kind == "int"].append((w, -1, r0 + col))
        # json.loads refuses a message with any number that is not JSON, read or not
        jobs[False].extend((None, -2, r0 + j) for j in t.unwanted.tolist())
        for as_int, items in jobs.items():
            if not items:
                continue
            ids = np.concatenate([it[2] for it in items])
            v, ok = parse_tokens(g, rs[ids], rl[ids], as_int=as_int, strict_json=True)
            n = match.size
            for k, (w, part, _) in enumerate(items):
                vk, okk = v[k * n : (k + 1) * n], ok[k * n : (k + 1) * n]
                if w is None:
                    pass
                elif part == 0:  # seconds of a stamp (ns must fit in int64: slow path else)
                    okk &= np.abs(vk) < _MAX_STAMP_S
                    out.values[w][rows] = vk * 1_000_000_000
                    out.present[w][rows] = okk
                elif part == 1:  # its nanoseconds: the seconds came just before
                    sec_ns = out.values[w][rows]  # a view where rows is a slice
                    total = sec_ns + vk
                    fits = ~sum_overflowed(sec_ns, vk, total)
                    out.values[w][rows] = total
                    out.present[w][rows] &= okk & fits
                else:
                    out.values[w][rows] = vk
                    out.present[w][rows] = okk
                if not okk.all():
                    bad[match[~okk]] = True  # not a JSON number, a fraction in an int: slow path

    def missing(self, want: Want) -> NoSuchField:
        """The error for a wanted field no message had."""
        return NoSuchField(want.path, list(self.seen))


__all__ = ["FieldPath", "JsonFields", "number_runs"]
