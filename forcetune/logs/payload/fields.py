"""What a per-sample reader asks of a payload decoder, and what it gets back.

The decoders of the three encodings (:mod:`~forcetune.logs.payload.json_fields`,
:mod:`~forcetune.logs.payload.protobuf_fields`, :mod:`~forcetune.logs.payload.cdr_fields`) share this
interface: they are built once per channel with the :class:`Want` list of the fields the
channel map needs, then :meth:`decode` many messages of one buffer at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from forcetune.logs.channel_map import STAMP_FIELDS, FieldPath, format_path


@dataclass(frozen=True)
class Want:
    """One value to extract from every message.

    Attributes
    ----------
    path : FieldPath
    kind : str
        ``float`` (a number, as float64), ``int`` (an integer kept exact, int64; time
        fields in ns) or ``stamp`` (a sec + nanosec message, as int64 ns).
    """

    path: FieldPath
    kind: str = "float"


@dataclass
class Decoded:
    """Values of many messages.

    Attributes
    ----------
    values : dict of Want to ndarray, shape (m,)
        float64 for ``float`` wants, int64 for ``int`` and ``stamp``.
    present : dict of Want to ndarray of bool, shape (m,)
        Whether the message holds the field (where not, the value is meaningless).
    failed : ndarray of bool, shape (m,)
        Messages that could not be decoded at all.
    """

    values: dict[Want, np.ndarray]
    present: dict[Want, np.ndarray]
    failed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


def empty(wants: list[Want], m: int) -> Decoded:
    """A :class:`Decoded` of ``m`` messages with nothing present yet."""
    return Decoded(
        {w: np.zeros(m, dtype=np.float64 if w.kind == "float" else np.int64) for w in wants},
        {w: np.zeros(m, dtype=bool) for w in wants},
        np.zeros(m, dtype=bool),
    )


class NotNumeric(ValueError):
    """A wanted field that exists but holds no number (a string, a boolean, a message)."""

    def __init__(self, path: FieldPath, what: str) -> None:
        super().__init__(f"field {path.text!r} is {what}, not a number")
        self.path = path
        self.what = what


class NoSuchField(ValueError):
    """A wanted field the schema (or the messages) do not have."""

    def __init__(self, path: FieldPath, available: list[str]) -> None:
        have = ", ".join(available[:40]) + (" ..." if len(available) > 40 else "")
        super().__init__(
            f"no field {path.text!r} (the messages have: {have or 'no numeric fields'})"
        )
        self.path = path
        self.available = available


def get_path(obj, parts: tuple[str | int, ...], getter=None):
    """Follow ``parts`` into a decoded object (dicts/lists, or attributes with ``getter``).

    Raises
    ------
    KeyError
        If the path does not exist.
    """
    for p in parts:
        if isinstance(p, int):
            try:
                obj = obj[p]
            except (IndexError, TypeError, KeyError):
                raise KeyError(p) from None
        elif getter is not None:
            obj = getter(obj, p)
        else:
            if not isinstance(obj, dict) or p not in obj:
                raise KeyError(p)
            obj = obj[p]
    return obj


def stamp_ns(obj, getter=None) -> int:
    """ns of a stamp object (``sec`` + ``nanosec`` or another pair of
    :data:`~forcetune.logs.channel_map.STAMP_FIELDS`).

    Raises
    ------
    KeyError
        If it holds none of the pairs.
    """
    for s, ns in STAMP_FIELDS:
        try:
            a = get_path(obj, (s,), getter)
            b = get_path(obj, (ns,), getter)
        except KeyError:
            continue
        return int(a) * 1_000_000_000 + int(b)
    raise KeyError("stamp")


def templates_in_turn(store: list, lock, limit: int, todo: np.ndarray, failed: np.ndarray, make):
    """The message templates to try, in turn, on the messages of a chunk still ``todo``.

    First the templates in ``store`` (shared by the chunks of a topic, which may be decoded
    on several threads: ``lock`` guards it), then new ones made by ``make(i)`` from the
    first message still ``todo``, up to ``limit`` in all.  A message that cannot be a
    template (``make`` gives None) is marked in ``failed`` and taken out of ``todo``.  The
    caller takes the messages a template matched out of ``todo`` before asking for the next.

    Parameters
    ----------
    store : list
    lock : threading.Lock
    limit : int
    todo, failed : ndarray of bool, shape (n,)
        Updated in place.
    make : callable
        ``make(i)`` -> template or None.

    Yields
    ------
    template
    """
    k = 0
    while todo.any():
        with lock:
            if k >= len(store):
                if len(store) >= limit:
                    return
                i = int(np.flatnonzero(todo)[0])
                t = make(i)
                if t is None:
                    todo[i] = False
                    failed[i] = True
                    continue
                store.append(t)
            t = store[k]
        k += 1
        yield t


def sum_overflowed(a: np.ndarray, b: np.ndarray, total: np.ndarray) -> np.ndarray:
    """Where the int64 sum ``total = a + b`` (computed in numpy) wrapped around.

    Parameters
    ----------
    a, b, total : ndarray of int64, shape (n,)

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    return ((a ^ total) & (b ^ total)) < 0


def numeric_leaves(obj, prefix: tuple = ()) -> list[tuple[tuple, object]]:
    """(path parts, value) of every number inside a decoded JSON value, in document
    order (booleans are not numbers)."""
    out = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.extend(numeric_leaves(v, (*prefix, k)))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.extend(numeric_leaves(v, (*prefix, i)))
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        out.append((prefix, obj))
    return out


def describe_value(v) -> str:
    """``a string``, ``a boolean``, ... for messages."""
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, dict):
        return "an object"
    if isinstance(v, list):
        return "an array"
    if v is None:
        return "null"
    return type(v).__name__


__all__ = [
    "Decoded",
    "NoSuchField",
    "NotNumeric",
    "Want",
    "describe_value",
    "empty",
    "format_path",
    "get_path",
    "numeric_leaves",
    "stamp_ns",
]
