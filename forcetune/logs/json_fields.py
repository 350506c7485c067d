"""Bulk decoding of per-sample JSON messages: the fields a channel map needs, as arrays.

``json.loads`` builds a dict (and a dozen objects) per message, which is what makes
reading a million JSON samples slow.  Logger output is regular: every message of a topic
has the same keys in the same order, only the numbers change.  So, for all the messages
of a chunk at once (numpy over the bytes):

1. The payloads are gathered into one byte array, one per line.
2. Strings are located (quote parity; a message with a backslash or an odd number of
   quotes goes to the slow path), and the number tokens outside strings are found
   (runs of ``0-9 . e E + -`` starting with a digit or ``-``).
3. A *template* is made from one message: ``json.loads`` gives its numeric leaves in
   document order, which are its number tokens in text order, so token ``j`` has a
   known field path; the template also keeps the message's *skeleton* (every byte
   that is not a number token: keys, punctuation, strings, ``true``/``null``).
4. Every message with as many tokens and an identical skeleton has the same structure
   as the template: its token ``j`` is the same field.  The wanted tokens are
   converted in bulk and exactly (:func:`forcetune.logs.numbers.parse_tokens`).
5. Messages that match no template (up to :data:`MAX_TEMPLATES` are made) are decoded
   one by one with ``json.loads`` -- the safe fallback, e.g. for ``NaN`` literals,
   escaped strings or a changed key order.
"""

from __future__ import annotations

import json

import numpy as np

from forcetune.logs.channel_map import STAMP_FIELDS, FieldPath, format_path
from forcetune.logs.fields import (
    Decoded,
    NoSuchField,
    NotNumeric,
    Want,
    describe_value,
    empty,
    get_path,
    numeric_leaves,
    stamp_ns,
)
from forcetune.logs.numbers import NUMBER_CHARS, NUMBER_START, parse_tokens

#: Templates kept per channel (distinct message shapes decoded in bulk).
MAX_TEMPLATES = 4
_QUOTE, _BACKSLASH, _SEP = 34, 92, 10


class _Template:
    """One message shape: its skeleton and where each wanted value is."""

    def __init__(self, skeleton: np.ndarray, ntok: int, columns: dict[Want, object]) -> None:
        self.skeleton = skeleton
        self.ntok = ntok
        self.columns = columns  # want -> int column, (sec, nsec) columns, "null" or None


def _resolve(doc, leaves_index: dict[tuple, int], want: Want):
    """Column(s) of ``want`` in a template, "null", None (absent); raises NotNumeric."""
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

    # -- one message, the slow and safe way ------------------------------------------
    def _one(self, payload: bytes, out: Decoded, i: int) -> None:
        try:
            doc = json.loads(payload)
        except (ValueError, UnicodeDecodeError):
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
                    out.values[w][i] = stamp_ns(v)
                except (KeyError, TypeError, ValueError):
                    raise NotNumeric(
                        w.path, f"{describe_value(v)} without sec + nanosec fields"
                    ) from None
            elif v is None:
                if w.kind != "float":
                    continue
                out.values[w][i] = np.nan
            elif isinstance(v, bool) or not isinstance(v, (int, float)):
                raise NotNumeric(w.path, describe_value(v))
            else:
                out.values[w][i] = int(v) if w.kind == "int" else float(v)
            out.present[w][i] = True
            self.found.add(w)

    def _template(self, payload: bytes, skeleton: np.ndarray, ntok: int, tokens: list[bytes]):
        try:
            doc = json.loads(payload)
        except (ValueError, UnicodeDecodeError):
            return None
        leaves = numeric_leaves(doc)
        if len(leaves) != ntok:  # NaN / Infinity literals, numbers the lexer misread
            return None
        for (_, v), tok in zip(leaves, tokens, strict=True):
            try:
                if float(tok) != float(v):
                    return None
            except ValueError:
                return None
        for parts, _ in leaves:
            self.seen.setdefault(format_path(parts))
        index = {parts: j for j, (parts, _) in enumerate(leaves)}
        columns = {w: _resolve(doc, index, w) for w in self.wants}
        return _Template(skeleton, ntok, columns)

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
        lens = (stops - starts).astype(np.int64)
        # A copy of the buffer span, every byte outside this channel's payloads blanked
        # (record headers, other channels): no gather, no index arrays.
        lo, hi = int(starts[0]), int(stops[-1]) + 1
        g = src[lo : min(hi, src.size)].copy()
        if g.size < hi - lo:
            g = np.append(g, np.uint8(_SEP))
        base = starts - lo
        total = g.size
        edge_p = np.zeros(total + 1, dtype=np.int8)
        edge_p[base] = 1
        edge_p[base + lens] -= 1
        payload = np.cumsum(edge_p[:-1], dtype=np.int8).view(bool)
        g[~payload] = _SEP
        line = np.diff(np.append(base, total))  # payload + blanked bytes up to the next

        is_q = g == _QUOTE
        bad = np.zeros(m, dtype=bool)
        if np.any(g == _BACKSLASH):
            bad |= np.logical_or.reduceat(g == _BACKSLASH, base)
        odd = np.bitwise_xor.reduceat(is_q.view(np.uint8), base).astype(bool)
        bad |= odd
        if bad.any():
            for i in np.flatnonzero(bad).tolist():
                is_q[base[i] : base[i] + line[i]] = False
        in_str = np.bitwise_xor.accumulate(is_q.view(np.uint8)).view(bool)
        num = NUMBER_CHARS[g] & ~in_str
        edge = np.diff(num.view(np.int8), prepend=np.int8(0), append=np.int8(0))
        rise = np.flatnonzero(edge == 1)
        fall = np.flatnonzero(edge == -1)
        real = NUMBER_START[g[rise]]
        tok_start, tok_len = rise[real], (fall - rise)[real]
        tok_msg = np.searchsorted(base, tok_start, side="right") - 1
        ntok = np.bincount(tok_msg, minlength=m)
        tok_bytes = np.bincount(tok_msg, weights=tok_len, minlength=m).astype(np.int64)
        skel_len = lens - tok_bytes
        first_tok = np.cumsum(ntok) - ntok
        # Tokens are maximal runs, so starts and ends never coincide.
        mark = np.zeros(total + 1, dtype=np.int8)
        mark[tok_start] = 1
        mark[tok_start + tok_len] = -1
        in_tok = np.cumsum(mark[:-1], dtype=np.int8).view(bool)
        skel = g[payload & ~in_tok]
        skel_base = np.cumsum(skel_len) - skel_len

        todo = ~bad
        for t_i in range(MAX_TEMPLATES + 1):
            if not todo.any():
                break
            if t_i >= len(self.templates):
                if len(self.templates) >= MAX_TEMPLATES:
                    break
                i = int(np.flatnonzero(todo)[0])
                a, k = int(first_tok[i]), int(ntok[i])
                toks = [
                    g[s : s + n].tobytes()
                    for s, n in zip(
                        tok_start[a : a + k].tolist(), tok_len[a : a + k].tolist(), strict=True
                    )
                ]
                sk = skel[skel_base[i] : skel_base[i] + skel_len[i]].copy()
                payload = g[base[i] : base[i] + lens[i]].tobytes()
                t = self._template(payload, sk, k, toks)
                if t is None:
                    todo[i] = False
                    bad[i] = True
                    continue
                self.templates.append(t)
            t = self.templates[t_i]
            cand = np.flatnonzero(todo & (ntok == t.ntok) & (skel_len == t.skeleton.size))
            if cand.size == 0:
                continue
            if cand.size == m:  # every message has this shape: the skeletons tile skel
                rows = skel.reshape(m, t.skeleton.size)
            else:
                rows = skel[skel_base[cand, None] + np.arange(t.skeleton.size)]
            match = cand[(rows == t.skeleton).all(axis=1)]
            if match.size == 0:
                continue
            todo[match] = False
            self._fill(t, match, g, tok_start, tok_len, first_tok, out, bad)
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

    def _fill(
        self, t: _Template, match, g, tok_start, tok_len, first_tok, out: Decoded, bad
    ) -> None:
        # All wanted tokens of a kind are converted in one call (fewer, larger groups).
        jobs: dict[bool, list[tuple[Want, int, np.ndarray]]] = {False: [], True: []}
        for w, col in t.columns.items():
            if col is None:
                continue
            self.found.add(w)
            if col == "null":
                out.values[w][match] = np.nan
                out.present[w][match] = True
            elif isinstance(col, tuple):
                jobs[True].append((w, 0, first_tok[match] + col[0]))
                jobs[True].append((w, 1, first_tok[match] + col[1]))
            else:
                jobs[w.kind == "int"].append((w, -1, first_tok[match] + col))
        for as_int, items in jobs.items():
            if not items:
                continue
            ids = np.concatenate([it[2] for it in items])
            v, ok = parse_tokens(g, tok_start[ids], tok_len[ids], as_int=as_int)
            n = match.size
            for k, (w, part, _) in enumerate(items):
                vk, okk = v[k * n : (k + 1) * n], ok[k * n : (k + 1) * n]
                if part == 1:  # nanoseconds of a stamp: seconds came just before
                    out.values[w][match] += vk
                    out.present[w][match] &= okk
                elif part == 0:
                    out.values[w][match] = vk * 1_000_000_000
                    out.present[w][match] = okk
                else:
                    out.values[w][match] = vk
                    out.present[w][match] = okk
                if not okk.all():
                    bad[match[~okk]] = True  # e.g. a fraction in an integer stamp: slow path

    def missing(self, want: Want) -> NoSuchField:
        """The error for a wanted field no message had."""
        return NoSuchField(want.path, list(self.seen))


__all__ = ["FieldPath", "JsonFields"]
