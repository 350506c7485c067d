"""Decimal number tokens (JSON) to float64 or int64 in bulk, exactly.

:func:`parse_tokens` converts many tokens of a byte buffer at once, with a handful of
numpy operations per token and no Python object per token.  Each token (up to
:data:`MAX_TOKEN` bytes) is loaded as three little-endian 64-bit words holding the 24
bytes that end with it, and read with SWAR ("SIMD within a register") arithmetic:

1. bytes before the token become ``'0'``, the sign byte too (it is remembered);
2. every byte must then be a digit, but for at most one ``'.'`` (and, in the
   exponent, nothing else): the digits are checked and the point located with
   byte-wise bit tricks;
3. the digits left of the point move one byte to the right, closing the gap, and each
   word's eight digits become an integer with three multiply-shift-mask steps: the
   mantissa ``M`` (up to 19 significant digits, exact in uint64) and the number of
   fraction digits;
4. a token with an exponent (``e``/``E``) is read as two tokens, the mantissa before
   the ``e`` and the signed integer after it.

The value is then ``M * 10**e10``:

- ``M < 2**53`` and ``|e10| <= 22``: one float64 multiplication or division of two
  exact operands, so correctly rounded (Clinger's fast path, as in every ``strtod``);
- otherwise, where ``numpy.longdouble`` is the x87 80-bit format (64-bit mantissa) and
  ``|e10| <= 27``: the product is formed in extended precision (``M`` and the power of
  ten are exact there, one rounding), then rounded to float64.  Double rounding can
  only go wrong when the extended result is exactly halfway between two doubles;
  those tokens are detected and left to Python;
- anything else (longer tokens, more digits, huge exponents, halfway cases) goes to
  Python's ``float``/``int``.

The result is bit-identical to Python's ``float(token)`` (or ``int(token)``) for every
token, and with ``strict_json`` to what ``json.loads`` gives: the JSON number grammar
is enforced (no ``+`` sign, no leading zeros, digits on both sides of the point) and an
integer token is an integer, so ``-0`` is ``0.0`` (tests check all of it).

Relies on numpy's definition of shifts by 64 or more bits (the result is 0).
"""

from __future__ import annotations

import re

import numpy as np

#: Longest token read in bulk, bytes (longer ones go to Python).
MAX_TOKEN = 24
#: Bytes a buffer needs before its first and after its last token to be read in
#: place (:func:`parse_tokens` copies the buffer otherwise).
PAD_BEFORE, PAD_AFTER = MAX_TOKEN, 8
#: Tokens converted together (see :func:`parse_tokens`).  Measured on the 1.2 M-message
#: JSON benchmark: 16384 reads it about 20 % faster than 4096 or 65536.
BLOCK = 16384
#: Bytes that can be part of a number.
NUMBER_CHARS = b"0123456789.eE+-"

_U = np.uint64
_ALL = _U(0xFFFFFFFFFFFFFFFF)
_LO7 = _U(0x7F7F7F7F7F7F7F7F)
_HI = _U(0x8080808080808080)
_ZEROS = _U(0x3030303030303030)  # eight '0'
_ES = _U(0x6565656565656565)  # 'e' ('E' | 0x20 is 'e')
_CASE = _U(0x2020202020202020)
_NOT_DIGIT = _U(0x7676767676767676)  # + (byte & 0x7F) sets the high bit iff byte >= 10
_ONES = _U(0x0101010101010101)
_POW10_F64 = np.array([10.0**i for i in range(23)])
_EXTENDED = np.finfo(np.longdouble).nmant >= 63
_POW10_LD = np.array([10**i for i in range(28)], dtype=np.longdouble) if _EXTENDED else None
# x87 extended numbers in 16 bytes, little-endian: the first 8 hold the 64-bit
# significand, so the bits a rounding to float64 drops can be read directly.
_X87 = (
    _EXTENDED
    and np.dtype(np.longdouble).itemsize == 16
    and np.array([1.5], np.longdouble).view(_U)[0] == _U(0xC000000000000000)
)
_JSON_NUMBER = re.compile(rb"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?")
_JSON_INT = re.compile(rb"-?(?:0|[1-9][0-9]*)")


def _byte_table(pred) -> np.ndarray:
    """Masks indexed by a window position ``p`` (0-24), shape (3, 25): in word ``i``,
    0xFF in every byte ``j = 8 * i + b`` with ``pred(j, p)``."""
    return np.array(
        [
            [sum(0xFF << (8 * b) for b in range(8) if pred(8 * i + b, p)) for p in range(25)]
            for i in range(3)
        ],
        dtype=_U,
    )


#: Window bytes at or after a position, and before it.
_FROM = _byte_table(lambda j, p: j >= p)
_BEFORE = ~_FROM
#: Scale of each word's high bit, to put a one-bit mask of three words in one float.
_WORD_SCALE = np.array([[2.0**-128], [2.0**-64], [1.0]])


def _zero_bytes(x: np.ndarray) -> np.ndarray:
    """High bit of every byte of ``x`` that is zero (exact: no carries between bytes)."""
    return ~((((x & _LO7) + _LO7) | x) & _HI) & _HI


def _flag_position(flags: np.ndarray, nw: int) -> np.ndarray:
    """Window position of the byte flagged (high bit) in ``flags`` (nw, n), which holds
    at most one flag; -1 if none.

    The words, scaled by 2**-64 per word from the last, are summed as one float64: with
    a single bit set that is exact, and its binary exponent is the position.
    """
    f = (flags.astype(np.float64) * _WORD_SCALE[3 - nw :]).sum(axis=0)
    _, e = np.frexp(f)  # a flag at window byte j: e = 8 * (j - 8 * (nw - 1)) + 8
    return np.where(f > 0, ((e.astype(np.int64) - 8) >> 3) + 8 * (nw - 1), -1)


def _eight_digits(d: np.ndarray) -> np.ndarray:
    """The integer of the eight digit values (0-9) in each word, first byte first."""
    d = (d * _U(10) + (d >> _U(8))) & _U(0x00FF00FF00FF00FF)
    d = (d * _U(100) + (d >> _U(16))) & _U(0x0000FFFF0000FFFF)
    return (d * _U(10000) + (d >> _U(32))) & _U(0xFFFFFFFF)


def words_at(words: np.ndarray, pos: np.ndarray, n: int) -> np.ndarray:
    """The ``8 * n`` bytes from each of ``pos`` as little-endian words, shape (n, len(pos)).

    ``words`` is the buffer viewed as aligned uint64 (with a word to spare after the
    last byte read); byte ``j`` is byte ``j % 8`` of word ``j // 8``.  Each word is put
    together from the two aligned words it straddles.
    """
    r = ((pos & 7) << 3).astype(_U)
    a = words[(pos >> 3) + np.arange(n + 1)[:, None]]
    return (a[:n] >> r) | (a[1:] << (_U(64) - r))


def _windows(words: np.ndarray, ends: np.ndarray, nw: int) -> np.ndarray:
    """The ``8 * nw`` bytes before each of ``ends`` (:func:`words_at`)."""
    return words_at(words, ends - 8 * nw, nw)


def _digits(buf, w, ends, lens, signed, points_ok: bool = True):
    """Read the last ``lens`` bytes of each window as digits with at most one point.

    Parameters
    ----------
    buf : ndarray of uint8
        The buffer the windows come from.
    w : ndarray of uint64, shape (nw, n)
        Windows (:func:`_windows`) ending at ``ends``, where the digits end.
    ends : ndarray of int64, shape (n,)
    lens : ndarray of int64, shape (n,)
        Bytes of the part, its sign included (1 to ``8 * nw``).
    signed : ndarray of bool, shape (n,)
        The part starts with a sign byte (checked by the caller).
    points_ok : bool
        Whether a point is allowed (not in an integer).

    Returns
    -------
    mant : ndarray of uint64
        The digits as an integer, the point left out.
    n_frac : ndarray of int64
        Digits after the point (0 without one).
    has_dot, ok : ndarray of bool
        ``ok`` is False where a byte is neither a digit nor the one point, there is no
        digit, or the mantissa may not fit in uint64 (20 digits or more).
    """
    nw = w.shape[0]
    size = 8 * nw
    tables = slice(3 - nw, 3)
    # Digit values; bytes before the first digit (the sign included) become 0.
    first = size - lens + signed
    d = (w ^ _ZEROS) & np.take(_FROM[tables], first + (24 - size), axis=1)
    not_digit = (((d & _LO7) + _NOT_DIGIT) | d) & _HI
    n = lens.size
    if points_ok:
        # Of the bytes a number can hold, only the point has bit 0 clear once XORed
        # with '0' (0x1E; e, E, + and - give 0x55, 0x75, 0x1B, 0x1D): those are the
        # candidates, checked against the buffer below.
        other = not_digit & (d << _U(7))
        points = not_digit ^ other
        ok = ~other.any(axis=0)
        ok &= (((points >> _U(7)) * _ONES) >> _U(56)).sum(axis=0) <= 1
        j_dot = _flag_position(points, nw)
        has_dot = j_dot >= 0
        ok &= ~has_dot | (buf[ends - size + j_dot] == 46)
        # Close the gap: bytes up to the point take the byte before them.
        shifted = d << _U(8)
        shifted[1:] |= d[:-1] >> _U(56)
        d ^= (d ^ shifted) & np.take(_BEFORE[tables], j_dot + 1 + (24 - size), axis=1)
        n_frac = np.where(has_dot, size - 1 - j_dot, 0)
    else:
        ok = ~not_digit.any(axis=0)
        has_dot = np.zeros(n, dtype=bool)
        n_frac = np.zeros(n, dtype=np.int64)
    v = _eight_digits(d)
    mant = v[-1].copy()
    if nw > 1:
        mant += v[-2] * _U(10**8)
    if nw > 2:
        mant += v[0] * _U(10**16)
        ok &= v[0] <= 1843  # 20 digits or more: may not fit in uint64
    ok &= lens - signed - has_dot >= 1  # no digit at all
    return mant, n_frac, has_dot, ok


def _python(raw, starts, lens, idx, out, ok, as_int, strict_json) -> None:
    pattern = _JSON_INT if as_int else _JSON_NUMBER
    for i in np.asarray(idx).tolist():
        tok = raw[starts[i] : starts[i] + lens[i]].tobytes()
        if strict_json and not pattern.fullmatch(tok):
            ok[i] = False
            continue
        try:
            if as_int:
                out[i] = int(tok)
            elif strict_json and _JSON_INT.fullmatch(tok):
                out[i] = float(int(tok))  # json.loads: an integer, then float(int)
            else:
                out[i] = float(tok)
            ok[i] = True
        except (ValueError, OverflowError):
            ok[i] = False


def _padded(raw: np.ndarray, starts: np.ndarray, ends: np.ndarray):
    """``raw`` as aligned words, with PAD_BEFORE / PAD_AFTER bytes around the tokens
    (copied only when they are missing); returns (bytes, words, shift of positions)."""
    if (
        starts.size
        and int(ends.min()) >= PAD_BEFORE
        and int(ends.max()) + PAD_AFTER <= raw.size - raw.size % 8
        and raw.ctypes.data % 8 == 0
    ):
        return raw, raw[: raw.size - raw.size % 8].view(_U), 0
    size = -(-(raw.size + PAD_BEFORE + PAD_AFTER) // 8) * 8
    buf = np.zeros(size, dtype=np.uint8)
    buf[PAD_BEFORE : PAD_BEFORE + raw.size] = raw
    return buf, buf.view(_U), PAD_BEFORE


def parse_tokens(
    raw: np.ndarray,
    starts: np.ndarray,
    lens: np.ndarray,
    *,
    as_int: bool = False,
    strict_json: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Convert the number tokens ``raw[starts[i] : starts[i] + lens[i]]``.

    Parameters
    ----------
    raw : ndarray of uint8
        The buffer.  Read in place when it is 8-byte aligned and has
        :data:`PAD_BEFORE` bytes before the first token and :data:`PAD_AFTER` after the
        last (and its length rounded down to 8 still covers them); copied otherwise.
    starts, lens : ndarray of int64, shape (n,)
        Token positions and lengths.
    as_int : bool
        Integers (int64, exact, like ``int(token)``): tokens with a point or an
        exponent fail.
    strict_json : bool
        Accept only JSON numbers and give what ``json.loads`` gives (an integer token
        is an integer: ``-0`` is 0).

    Returns
    -------
    values : ndarray of float64 (int64 with ``as_int``), shape (n,)
    ok : ndarray of bool
        False where the token is not a number (the value is then meaningless).
    """
    starts = np.asarray(starts, dtype=np.int64)
    lens = np.asarray(lens, dtype=np.int64)
    n = starts.size
    out = np.zeros(n, dtype=np.int64 if as_int else np.float64)
    ok = np.zeros(n, dtype=bool)
    if n == 0:
        return out, ok
    bulk = (lens >= 1) & (lens <= MAX_TOKEN)
    slow = [np.flatnonzero(~bulk)]
    idx = np.flatnonzero(bulk)
    if idx.size:
        buf, words, shift = _padded(raw, starts[idx], starts[idx] + lens[idx])
        # In blocks: few enough passes over large enough arrays that numpy's per-call
        # cost is small, small enough that a block's arrays stay in the CPU cache.
        # Tokens with an exponent (rare in logs) are read together at the end.
        later = []
        for a in range(0, idx.size, BLOCK):
            b = idx[a : a + BLOCK]
            t = _Tokens(buf, words, starts[b] + shift, lens[b], as_int)
            t.digits()
            retried = not as_int and not t.fine.all()
            if retried:
                later.append(b[~t.fine])
            _finish(t, b, out, ok, slow, as_int, strict_json, retried)
        if later:
            b = np.concatenate(later)
            t = _Tokens(buf, words, starts[b] + shift, lens[b], as_int)
            t.exponent()
            _finish(t, b, out, ok, slow, as_int, strict_json)
    todo = np.concatenate(slow)
    if todo.size:
        _python(raw, starts, lens, todo, out, ok, as_int, strict_json)
    return out, ok


class _Tokens:
    """Tokens being read: their windows, sign, mantissa, point and exponent."""

    def __init__(self, buf, words, starts, lens, as_int: bool) -> None:
        self.buf, self.words, self.starts, self.lens = buf, words, starts, lens
        self.as_int = as_int
        self.ends = starts + lens
        self.nw = -(-int(lens.max()) // 8)
        self.w = _windows(words, self.ends, self.nw)
        self.c0 = buf[starts]
        self.neg = self.c0 == 45
        self.signed = self.neg | (self.c0 == 43)
        self.m_len = lens  # bytes before the exponent mark (all without one)
        self.e10 = np.zeros(lens.size, dtype=np.int64)
        self.has_e = np.zeros(lens.size, dtype=bool)

    def digits(self) -> None:
        """Read every token as digits with at most one point (``fine`` where it is)."""
        self.mant, self.n_frac, self.has_dot, self.fine = _digits(
            self.buf, self.w, self.ends, self.lens, self.signed, points_ok=not self.as_int
        )

    def exponent(self) -> None:
        """Read every token as a mantissa, a mark (e, E) and a signed integer."""
        nw, lens, buf = self.nw, self.lens, self.buf
        marks = _zero_bytes((self.w | _CASE) ^ _ES)
        marks &= np.take(_FROM[3 - nw :], MAX_TOKEN - lens, axis=1) & _HI
        single = (((marks >> _U(7)) * _ONES) >> _U(56)).sum(axis=0) == 1
        j_e = np.where(single, _flag_position(marks, nw), 8 * nw - 1)
        x_len = 8 * nw - 1 - j_e  # bytes after the mark
        c1 = buf[self.ends - np.maximum(x_len, 1)]
        x_signed = ((c1 == 45) | (c1 == 43)) & (x_len >= 1)
        xv, _, _, x_ok = _digits(buf, self.w, self.ends, np.maximum(x_len, 1), x_signed, False)
        x_ok &= single & (x_len >= 1) & (x_len - x_signed <= 4)
        self.m_len = lens - x_len - 1
        em = np.clip(self.m_len, 1, 8 * nw)
        mw = _windows(self.words, self.starts + em, nw)
        self.mant, self.n_frac, self.has_dot, m_ok = _digits(
            buf, mw, self.starts + em, em, self.signed
        )
        self.fine = m_ok & x_ok & (self.m_len >= 1)
        xv = xv.astype(np.int64)
        self.e10 = np.where(c1 == 45, -xv, xv)
        self.has_e = single


def _finish(t: _Tokens, idx, out, ok, slow, as_int, strict_json, retried=False) -> None:
    """Check the grammar, convert the tokens that are ``fine`` and store them at ``idx``;
    the others go to ``slow`` (but for those not ``fine``, if ``retried`` later)."""
    fine = t.fine
    if strict_json:
        # No '+', no leading zero (0 stands alone before the point or the exponent),
        # digits on both sides of the point.
        lead_zero = t.buf[t.starts + t.signed] == 48
        digits_before = t.m_len - t.signed - t.has_dot - t.n_frac
        fine = fine & (t.c0 != 43) & ~(lead_zero & (digits_before > 1)) & (digits_before >= 1)
        fine &= ~t.has_dot | (t.n_frac >= 1)
    if as_int:
        fine &= ~t.has_dot & (t.mant < _U(1 << 63))
        v = t.mant.astype(np.int64)
        out[idx] = np.where(t.neg, -v, v)
        ok[idx] = fine
        slow.append(idx[~fine])  # Python says what these are (-2**63 fits, 1.5 does not)
        return
    mant = t.mant
    e10 = t.e10 - t.n_frac
    zero = mant == 0
    scale = np.minimum(np.abs(e10), 27)
    up = e10 > 0
    if _EXTENDED:
        # Every mantissa (< 2**64) and power of ten up to 10**27 is exact in extended
        # precision: one rounding there, a second to float64 that is exact unless the
        # first landed halfway between two doubles (those are left to Python).
        ld = mant.astype(np.longdouble)
        p = _POW10_LD[scale]
        if up.any():
            ld = np.where(up, ld * p, ld / p)
        else:
            ld /= p
        if _X87:
            bits = ld.view(_U)[0::2]
        else:
            frac, _ = np.frexp(ld)
            bits = (frac * np.longdouble(2.0**64)).astype(_U)
        fast = fine & (zero | ((np.abs(e10) <= 27) & ((bits & _U(0x7FF)) != _U(0x400))))
        val = ld.astype(np.float64)
    else:
        # Clinger's fast path only: the mantissa and the power of ten exact in float64.
        mf = mant.astype(np.float64)
        p = _POW10_F64[np.minimum(scale, 22)]
        val = np.where(up, mf * p, mf / p)
        fast = fine & (zero | ((mant < _U(1 << 53)) & (np.abs(e10) <= 22)))
    # json.loads reads an integer token as an int: "-0" is 0, not -0.0.
    negative = t.neg & ~(strict_json & zero & ~t.has_dot & ~t.has_e)
    np.negative(val, out=val, where=negative)
    out[idx] = val
    ok[idx] = fast
    # Python takes the rest, but for what a later pass reads (exponents).
    slow.append(idx[~fast & t.fine] if retried else idx[~fast])
