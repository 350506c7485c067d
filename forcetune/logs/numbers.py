"""Decimal number tokens (JSON, CSV) to float64 in bulk, exactly.

:func:`parse_tokens` converts many tokens of a byte buffer with numpy: it reads the
sign, the mantissa digits (up to 19 significant ones), the position of the decimal point and the
exponent of every token at once, then forms ``mantissa * 10**e10``:

- mantissa < 2**53 and ``|e10| <= 22``: one float64 multiplication or division of two
  exact operands, so correctly rounded (Clinger's fast path, as in every ``strtod``);
- otherwise, where ``numpy.longdouble`` is the x87 80-bit format (64-bit mantissa) and
  ``|e10| <= 27``: the product is formed in extended precision (mantissa and power of
  ten are exact there, one rounding), then rounded to float64.  Double rounding can
  only go wrong when the extended result is exactly halfway between two doubles;
  those tokens are detected and left to Python's ``float``;
- anything else (more digits, huge exponents, odd spellings) goes to Python's
  ``float``.

The result is bit-identical to ``float(token)`` for every token (tests check it).
"""

from __future__ import annotations

import numpy as np

_POW10_U64 = np.array([10**i for i in range(20)], dtype=np.uint64)
_POW10_F64 = np.array([10.0**i for i in range(23)])
_EXTENDED = np.finfo(np.longdouble).nmant >= 63
_POW10_LD = np.array([10**i for i in range(28)], dtype=np.longdouble) if _EXTENDED else None
#: Longest token handled in bulk, bytes.
MAX_TOKEN = 32

#: Bytes that can be part of a number / can start one.
NUMBER_CHARS = np.zeros(256, dtype=bool)
NUMBER_CHARS[list(b"0123456789.eE+-")] = True
NUMBER_START = np.zeros(256, dtype=bool)
NUMBER_START[list(b"0123456789-")] = True


def _python(raw: np.ndarray, starts: np.ndarray, lens: np.ndarray, idx, out, ok, as_int):
    for i in np.asarray(idx).tolist():
        tok = raw[starts[i] : starts[i] + lens[i]].tobytes()
        try:
            out[i] = int(tok) if as_int else float(tok)
            ok[i] = True
        except (ValueError, OverflowError):
            ok[i] = False


def parse_tokens(
    raw: np.ndarray, starts: np.ndarray, lens: np.ndarray, *, as_int: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Convert the number tokens ``raw[starts[i] : starts[i] + lens[i]]``.

    Tokens are grouped by length and then by shape (where the sign, the decimal
    point and the exponent are); within a group every row of digits is read with one
    integer dot product, so the cost is a few numpy operations per group, not per
    token.

    Parameters
    ----------
    raw : ndarray of uint8
        The buffer.
    starts, lens : ndarray of int64, shape (n,)
        Token positions and lengths.
    as_int : bool
        Integers (int64, exact): tokens with a fraction or an exponent fail.

    Returns
    -------
    values : ndarray of float64 (int64 with ``as_int``), shape (n,)
    ok : ndarray of bool
        False where the token is not a number (the value is then meaningless).
    """
    n = starts.size
    out = np.zeros(n, dtype=np.int64 if as_int else np.float64)
    ok = np.zeros(n, dtype=bool)
    if n == 0:
        return out, ok
    slow: list[np.ndarray] = []
    order = np.argsort(np.minimum(lens, MAX_TOKEN + 1).astype(np.int8), kind="stable")
    sl = lens[order]
    bounds = np.flatnonzero(np.diff(sl)) + 1
    for idx in np.split(order, bounds):
        width = int(lens[idx[0]])
        if width > MAX_TOKEN or width < 1 or int(starts[idx].max()) + width > raw.size:
            slow.append(idx)
            continue
        rows = np.lib.stride_tricks.sliding_window_view(raw, width)[starts[idx]]
        neg = rows[:, 0] == 45
        is_dot = rows == 46
        is_e = (rows == 101) | (rows == 69)
        n_dot = is_dot.sum(1, dtype=np.int8)
        n_e = is_e.sum(1, dtype=np.int8)
        d_pos = np.where(n_dot > 0, is_dot.argmax(1), width).astype(np.int16)
        e_pos = np.where(n_e > 0, is_e.argmax(1), width).astype(np.int16)
        e_sign = np.zeros(idx.size, dtype=np.uint8)
        has_e = (n_e == 1) & (e_pos < width - 1)
        if has_e.any():
            e_sign[has_e] = rows[has_e, e_pos[has_e] + 1]
        e_code = np.where(e_sign == 45, 1, np.where(e_sign == 43, 2, 0)).astype(np.int16)
        simple = (n_dot <= 1) & (n_e <= 1) & ((n_e == 0) | (e_pos > d_pos))
        # Shape key: sign (1 bit), point and exponent columns (6 bits each), exponent sign.
        key = neg.astype(np.int16) | (d_pos << 1) | (e_pos << 7) | (e_code << 13)
        slow.append(idx[~simple])
        key = np.where(simple, key, -1)
        present = np.flatnonzero(np.bincount(key[simple])) if simple.any() else []
        for k in np.asarray(present).tolist():
            members = np.flatnonzero(key == k) if len(present) > 1 else np.flatnonzero(simple)
            sign, dp, ep, ec = k & 1, (k >> 1) & 0x3F, (k >> 7) & 0x3F, k >> 13
            es = {0: 0, 1: 45, 2: 43}[ec]
            mcols = [c for c in range(sign, min(ep, width)) if c != dp]
            ecols = list(range(ep + 1 + (es != 0), width)) if ep < width else []
            n_frac = sum(1 for c in mcols if c > dp)
            sub = rows[members]
            digits = sub - np.uint8(48)
            if not mcols or (ep < width and not ecols):
                slow.append(idx[members])
                continue
            # Every byte is a number character (the callers' lexers make sure): with
            # the point and the exponent mark where the shape says, the rest are
            # digits if no sign is anywhere but where the shape puts it.
            signs = (sub == 45) | (sub == 43)
            valid = signs.sum(1, dtype=np.int8) == sign + (es != 0)
            mdig = digits[:, mcols]
            nm = len(mcols)
            if nm > 19:  # only leading zeros may go beyond 19 digits
                valid &= ~(mdig[:, : nm - 19] != 0).any(1)
                mdig = mdig[:, nm - 19 :]
                nm = 19
            f = mdig.astype(np.float64)
            if nm <= 15:  # partial sums < 2**53: exact in float64, so a BLAS product
                w = np.array([10.0 ** (nm - 1 - i) for i in range(nm)])
                mant = (f @ w).astype(np.uint64)
            else:
                lo = 9
                w_hi = np.array([10.0 ** (nm - lo - 1 - i) for i in range(nm - lo)])
                w_lo = np.array([10.0 ** (lo - 1 - i) for i in range(lo)])
                mant = (f[:, : nm - lo] @ w_hi).astype(np.uint64) * np.uint64(10**lo) + (
                    f[:, nm - lo :] @ w_lo
                ).astype(np.uint64)
            e10 = -n_frac
            if ecols:
                ew = np.array(
                    [10 ** (len(ecols) - 1 - i) for i in range(len(ecols))], dtype=np.int64
                )
                ev = digits[:, ecols].astype(np.int64) @ ew
                valid &= (digits[:, ecols] < 10).all(1)
                e10 = np.where(es == 45, -ev, ev) - n_frac
                valid &= len(ecols) <= 4
            e10 = np.broadcast_to(np.asarray(e10, dtype=np.int64), mant.shape)
            tgt = idx[members]
            if as_int:
                fits = valid & (n_frac == 0) & (ep >= width) & (mant < np.uint64(1 << 63))
                v = mant.astype(np.int64)
                out[tgt] = -v if sign else v
                ok[tgt] = fits
                slow.append(tgt[~valid])
                continue
            fast = valid & (mant < np.uint64(1 << 53)) & (np.abs(e10) <= 22)
            mf = mant.astype(np.float64)
            val = np.where(
                e10 >= 0,
                mf * _POW10_F64[np.clip(e10, 0, 22)],
                mf / _POW10_F64[np.clip(-e10, 0, 22)],
            )
            rest = np.flatnonzero(valid & ~fast & (np.abs(e10) <= 27))
            if _EXTENDED and rest.size:
                ml = mant[rest].astype(np.longdouble)
                er = e10[rest]
                ld = np.where(
                    er >= 0,
                    ml * _POW10_LD[np.clip(er, 0, 27)],
                    ml / _POW10_LD[np.clip(-er, 0, 27)],
                )
                frac, _ = np.frexp(ld)
                bits = (frac * np.longdouble(2.0**64)).astype(np.uint64)
                halfway = (bits & np.uint64(0x7FF)) == np.uint64(0x400)
                val[rest] = ld.astype(np.float64)
                fast[rest[~halfway]] = True
            out[tgt] = -val if sign else val
            ok[tgt] = fast
            slow.append(tgt[valid & ~fast])
            slow.append(tgt[~valid])
    if slow:
        todo = np.concatenate(slow)
        if todo.size:
            _python(raw, starts, lens, todo, out, ok, as_int)
    return out, ok
