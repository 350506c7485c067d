"""The notebook API's own words: errors that name parameters, warnings that show.

The domain functions speak to both surfaces, and their messages were written for the
command line (``give it with --excitation FILE``).  :func:`api_function` wraps a public
function of :mod:`forcetune.api` so that, on that surface:

- a call that does not fit the signature (an unknown or misspelt keyword, a missing
  argument) is an :class:`~forcetune.errors.InputError` naming the parameter, not
  Python's bare ``TypeError``;
- the message of every :class:`~forcetune.errors.ForcetuneError` it raises names the
  API's parameters (``sample_rate_hz=1024``, ``force=True``) instead of the command
  line's flags (:func:`in_api_words`), the exception itself kept (type, details,
  traceback);
- each warning of its result is also issued through :mod:`warnings`, in a
  :class:`~forcetune.errors.ForcetuneWarning` category (:func:`category_of`), at the
  caller's line, so that a notebook shows it and a script can filter it.

The command line does not go through this module: it prints the lists as before.
"""

from __future__ import annotations

import difflib
import functools
import inspect
import re
import reprlib
import warnings
from collections.abc import Callable, Iterable, Mapping
from typing import Any, ParamSpec, TypeVar

from forcetune.errors import (
    DataQualityWarning,
    ForcetuneError,
    ForcetuneWarning,
    InputError,
    LimitsWarning,
    RobustnessWarning,
)

P = ParamSpec("P")
R = TypeVar("R")

#: The command-line commands the messages name, and the API call that does the same.
COMMANDS = {
    "excite": "design_excitation",
    "simulate": "simulate",
    "identify": "identify",
    "tune": "tune",
    "verify": "verify",
}

#: Flags whose API parameter is named differently, by stage (``*``: every stage).  A flag
#: not listed is its parameter with ``-`` as ``_`` (``--peak-force`` -> ``peak_force``).
PARAMETERS = {
    "*": {
        "fs": "sample_rate_hz",
        "band": "band_hz",
        "period": "period_s",
        "phases": "phase_method",
        "coeffs": "coefficients",
        "map": "channel_map",
        "fade": "fade_s",
        "mass": "mass_kg",
        "iterate": "iterations",
        "perturb-range": "perturb_ranges",
        "magnitude-tol": "spec",
        "phase-tol": "spec",
    },
}

#: The design's options are :class:`~forcetune.compensator.options.TuneOptions` fields:
#: in the messages of ``tune`` (other than its own parameters), these flags name one.
TUNE_OPTIONS = {
    "fs": "sample_rate_hz",
    "band": "band_hz",
    "form": "form",
    "force-feedback": "force_feedback",
    "max-command-gain": "max_command_gain",
    "max-noise-gain": "max_noise_gain",
    "mc-draws": "mc_draws",
    "delay-range": "drift=DriftRanges(transport_delay_s=...)",
    "valve-range": "drift=DriftRanges(valve_bandwidth=...)",
    "gain-range": "drift=DriftRanges(loop_gain=...)",
}

#: Flags that take a word (quoted as a string), and flags that take a file (the API
#: takes the object or the path).
WORD_FLAGS = {"mode", "form", "force-feedback", "kind", "grid", "phases", "shape"}
FILE_FLAGS = {"excitation", "model", "coeffs", "map", "rig", "history"}

_NUMBER = r"-?(?:\d+\.?\d*|\.\d+)(?:e[+-]?\d+)?"
_COMMAND = re.compile(r"`forcetune (\w+)((?: [^`]*)?)`")
_FLAG = re.compile(
    rf"--(?P<flag>[a-z][a-z0-9-]*)"
    rf"(?P<value>(?: {_NUMBER}){{1,2}}(?![\w.])| [A-Z][A-Z_]*(?:\.json)?\b| [a-z][\w.-]*)?"
)
#: A value the command line's help writes as a placeholder (``--peak-force N``).
_PLACEHOLDER = re.compile(r"[A-Z][A-Z_]*(?:\.json)?")
#: Flags that switch something on (no value).
SWITCHES = {"force", "nonlinear", "no-noise", "no-dynamic", "json", "serial"}

# The words that put a warning of any stage in a category of its own.
_LIMITS = re.compile(r"\b(stroke|velocity|limit event|valve saturat|over the limit)", re.I)
_DATA = re.compile(r"\b(covariance|coherence|measured periods|FRFs were measured)", re.I)
# Notes about a good result, not a shortfall (the base category): which model form
# describes the inner loop, and that a design feeds back the force.
_NOTES = re.compile(r"^inner loop: a pure delay .* describes|feeds back the measured force")
_DEFAULT_CATEGORY = {
    "identify": DataQualityWarning,
    "tune": RobustnessWarning,
    "verify": RobustnessWarning,
}


def in_api_words(message: str, stage: str) -> str:
    """``message`` with the command line's flags and commands in the API's words.

    Parameters
    ----------
    message : str
        A message of the domain functions (errors or warnings).
    stage : {"excite", "simulate", "identify", "tune", "verify"}
        The API function it comes out of (in ``tune``'s messages a flag of the design
        is a field of its ``options``, a :class:`~forcetune.compensator.options.TuneOptions`).

    Examples
    --------
    >>> in_api_words("design it with `forcetune excite --fs 1024`", "simulate")
    'design it with `design_excitation(sample_rate_hz=1024)`'
    >>> in_api_words("met over 0.5-4 Hz (--band 0.5 4)", "tune")
    'met over 0.5-4 Hz (options=TuneOptions(band_hz=(0.5, 4)))'
    >>> in_api_words("excite again with `forcetune excite --periods 4`", "identify")
    'excite again with `design_excitation(periods=4)`'
    """

    def command(m: re.Match[str]) -> str:
        cmd = COMMANDS.get(m.group(1))
        if cmd is None:
            return m.group(0)
        args = [_argument(f, cmd) for f in _FLAG.finditer(m.group(2))]
        return f"`{cmd}({', '.join(a if '=' in a else a + '=...' for a in args)})`"

    text = _COMMAND.sub(command, message)
    return _FLAG.sub(lambda m: _argument(m, stage), text)


def _argument(m: re.Match[str], stage: str) -> str:
    """One flag (and the value it takes) as the API's ``name=value``."""
    flag, value = m.group("flag"), m.group("value") or ""
    placeholder = _PLACEHOLDER.fullmatch(value.strip()) is not None
    is_number = bool(value) and re.fullmatch(_NUMBER, value.split()[0]) is not None
    takes_word = flag in WORD_FLAGS | FILE_FLAGS
    if placeholder:
        value, rest = "", ""
    elif value and takes_word == is_number:  # not the flag's value: it stays in the sentence
        value, rest = "", value
    else:
        rest = ""
    value = value.strip()
    if flag == "force" and not value:
        return "force=True" + rest
    in_design = flag in TUNE_OPTIONS and stage == "tune"
    if in_design:
        name = TUNE_OPTIONS[flag]
    else:
        name = PARAMETERS["*"].get(flag, flag.replace("-", "_"))
    if name.endswith("...)"):
        text = name
    elif flag in FILE_FLAGS:
        text = f"{name}=..."
    elif flag in WORD_FLAGS and value:
        text = f"{name}={value!r}"
    elif value:
        numbers = value.split()
        text = f"{name}=({', '.join(numbers)})" if len(numbers) == 2 else f"{name}={numbers[0]}"
    elif placeholder or (m.start() > 0 and flag not in SWITCHES):
        text = f"{name}=..."  # a parameter named inside a sentence: give it a value
    else:
        text = name
    if in_design:
        text = f"options=TuneOptions({text})" if stage == "tune" else f"TuneOptions({text})"
    return text + rest


def category_of(message: str, stage: str) -> type[ForcetuneWarning]:
    """The warning category of a message of ``stage``.

    A note about a good result (a pure delay describes the inner loop only over part of
    the band, where the delay-rational model does; a design that feeds back the force)
    is a plain :class:`ForcetuneWarning`; a message about a rig limit (stroke,
    velocity, limit events, valve saturation) a :class:`LimitsWarning`; one about the
    data (coherence, measured periods, a missing covariance) a
    :class:`DataQualityWarning`; otherwise the stage's own: ``identify`` data quality,
    ``tune`` and ``verify`` robustness.
    """
    if _NOTES.search(message):
        return ForcetuneWarning
    if _LIMITS.search(message):
        return LimitsWarning
    if _DATA.search(message):
        return DataQualityWarning
    return _DEFAULT_CATEGORY.get(stage, ForcetuneWarning)


def issue_warnings(messages: Iterable[str], stage: str, stacklevel: int = 1) -> None:
    """Issue each message through :mod:`warnings`, in its category, in the API's words
    (``stacklevel`` as :func:`warnings.warn`'s, counted from the caller)."""
    for message in messages:
        warnings.warn(
            in_api_words(message, stage), category_of(message, stage), stacklevel=stacklevel + 1
        )


def api_function(
    stage: str,
    *,
    name: str | None = None,
    warnings_of: Callable[[Any], Iterable[str]] | None = None,
    checks: Mapping[str, Callable[[str, Any], object]] | None = None,
    options: type | None = None,
) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """Wrap a public function of :mod:`forcetune.api` (signature and types kept).

    Parameters
    ----------
    stage : str
        The stage of :func:`in_api_words`.
    name : str, optional
        The function's public name (default its own).
    warnings_of : callable, optional
        The warnings of the function's result, issued through :mod:`warnings`.
    checks : mapping of str to callable, optional
        ``check(parameter, value)`` for the parameters the call gives, before the call
        (each raises :class:`~forcetune.errors.InputError` naming the parameter).
    options : type, optional
        The options dataclass the function takes: an unknown keyword that is one of its
        fields is named as such in the error.
    """

    def wrap(func: Callable[P, R]) -> Callable[P, R]:
        signature = inspect.signature(func)
        public = name or func.__name__

        @functools.wraps(func)
        def call(*args: P.args, **kwargs: P.kwargs) -> R:
            bound = _bind(public, signature, args, kwargs, options)
            for key, value in bound.arguments.items():
                if checks and key in checks:
                    checks[key](key, value)
            try:
                result = func(*args, **kwargs)
            except ForcetuneError as exc:
                if exc.args and isinstance(exc.args[0], str):
                    exc.args = (in_api_words(exc.args[0], stage), *exc.args[1:])
                raise
            if warnings_of is not None:
                issue_warnings(warnings_of(result), stage, stacklevel=2)
            return result

        call.__name__ = call.__qualname__ = public
        return call

    return wrap


def _bind(
    name: str,
    signature: inspect.Signature,
    args: tuple[object, ...],
    kwargs: dict[str, object],
    options: type | None,
) -> inspect.BoundArguments:
    """The call's arguments, or an InputError in the API's words if they do not fit."""
    params = signature.parameters
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    known = [p for p, v in params.items() if v.kind is not inspect.Parameter.VAR_KEYWORD]
    for key in kwargs:
        if key in params or takes_any:
            continue
        raise InputError(
            f"{key}={_short(kwargs[key])}: {name}() has no parameter {key!r} (its parameters:"
            f" {', '.join(known)}){_did_you_mean(key, name, known, options)}"
        )
    try:
        return signature.bind(*args, **kwargs)
    except TypeError as exc:
        raise InputError(f"{name}(): {exc}") from None


def _did_you_mean(key: str, name: str, known: list[str], options: type | None) -> str:
    """The parameter (or options field) an unknown keyword probably meant."""
    flag = key.replace("_", "-")
    fields = list(getattr(options, "__dataclass_fields__", {}))
    meant = TUNE_OPTIONS.get(flag) if options is not None else None
    meant = meant or PARAMETERS["*"].get(flag)
    close = difflib.get_close_matches(key, known + fields, n=1, cutoff=0.6)
    guess = meant if meant and meant in known + fields else (close[0] if close else None)
    if guess is None:
        return ""
    if guess in fields and guess not in known and options is not None:
        kind = options.__name__
        return f"; did you mean {name}(..., options={kind}({guess}=...))?"
    return f"; did you mean {guess}?"


def _short(value: object) -> str:
    """``value``'s repr, arrays by their shape and dtype."""
    shape = getattr(value, "shape", None)
    if shape is not None and getattr(value, "dtype", None) is not None:
        return f"<array of shape {tuple(shape)}, dtype {value.dtype}>"  # type: ignore[attr-defined]
    return reprlib.repr(value)
