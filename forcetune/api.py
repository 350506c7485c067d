"""The main steps for notebooks and scripts, on plain data (arrays and dataclasses).

Everything here is a thin, typed entry to a function of the domain packages; nothing is
written to disk.  The README's "Python API" section (``examples/api_session.py``, which
the tests run and type-check) is the shortest session::

    import forcetune as ft

    exc = ft.design_excitation(band_hz=(0.5, 20.0), peak=0.002)      # a Multisine
    run = ft.simulate("peaking-loop", exc, seed=1)                    # or the rig's arrays:
    x_cmd, x_p, f, x_st = (run.log.signal(n).values for n in ("x_cmd", "x_p", "f", "x_st"))
    log = ft.log_from_arrays(1024.0, x_cmd=x_cmd, x_p=x_p, f=f, x_st=x_st)
    model = ft.identify(log, excitation=exc)                          # an IdentifiedModel
    tuned = ft.tune(model, ft.TuneOptions(mc_draws=40), rig="peaking-loop")  # a TuneResult
    g_r, g_y, *g_f = tuned.coefficients.to_control()                  # discrete, dt = 1/1024

The rig is given the same way everywhere: a :class:`~forcetune.rig.Rig`, a bundled
rig's name or a rig file's path.  Options are keyword-only parameters, or typed option
dataclasses (:class:`~forcetune.compensator.options.TuneOptions`, ``Spec``).

Errors and warnings, in this module's words (:mod:`forcetune.surface`):

- every input it cannot use raises :class:`~forcetune.errors.InputError` (a
  ``ValueError``) naming the parameter, the value and the rule, including an unknown
  keyword; ``tune`` raises :class:`~forcetune.errors.Refused` for an unstable,
  over-stroke or off-spec design unless ``force=True``;
- each warning of a result (``model.warnings``, ``tuned.warnings``, ``result.warnings``)
  is also issued through :mod:`warnings` as a
  :class:`~forcetune.errors.DataQualityWarning`, ``RobustnessWarning`` or
  ``LimitsWarning`` (all :class:`~forcetune.errors.ForcetuneWarning`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from forcetune.compensator.design import design
from forcetune.compensator.options import TuneOptions
from forcetune.errors import InputError
from forcetune.excitation.grid import GRIDS
from forcetune.excitation.multisine import PHASE_METHODS, Multisine, design_multisine
from forcetune.logs import Log, Signal, open_log
from forcetune.pipeline.identify import identify as identify_logs
from forcetune.pipeline.verify import verify as verify_compensator
from forcetune.rig import Rig, load_rig
from forcetune.simulator.run import simulate as simulate_rig
from forcetune.surface import api_function
from forcetune.sysid.model import IdentifiedModel, load_model

if TYPE_CHECKING:
    from forcetune.compensator.tune_result import TuneResult

#: Units of the signals :func:`log_from_arrays` takes.
UNITS = {"x_cmd": "m", "x_p": "m", "f": "N", "x_st": "m", "f_des": "N", "u": "V", "dp": "Pa"}

#: What the rig runs (:func:`log_from_arrays`, :func:`simulate`).
MODES = ("position", "force")

RigLike = Rig | str | os.PathLike[str]


# -- the checks of the arguments, each naming the parameter, the value and the rule ------


def _number(name: str, value: object, *, positive: bool = False, optional: bool = False) -> float:
    if value is None and optional:
        return float("nan")
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(
            f"{name}={value!r}: must be a number (int or float), got {type(value).__name__}"
        )
    x = float(value)
    if not np.isfinite(x):
        raise InputError(f"{name}={value!r}: must be a finite number")
    if positive and x <= 0:
        raise InputError(f"{name}={value!r}: must be positive")
    return x


def _count(name: str, value: object, least: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        raise InputError(f"{name}={value!r}: must be a whole number of at least {least}")
    return int(value)


def _band(name: str, value: object, optional: bool = True) -> None:
    if value is None and optional:
        return
    if not (isinstance(value, Sequence | np.ndarray) and len(value) == 2):
        raise InputError(f"{name}={value!r}: must be two frequencies (f_lo, f_hi) in Hz")
    lo, hi = (_number(name, v) for v in value)
    if not 0 <= lo < hi:
        raise InputError(f"{name}={value!r}: must be an increasing band (0 <= f_lo < f_hi), Hz")


def _choice(name: str, value: object, choices: Sequence[str]) -> None:
    if value not in choices:
        raise InputError(f"{name}={value!r}: must be one of {', '.join(map(repr, choices))}")


def _instance(name: str, value: object, kinds: tuple[type, ...], what: str) -> None:
    if not isinstance(value, kinds):
        raise InputError(f"{name}={value!r}: must be {what}, got {type(value).__name__}")


def _rig(name: str, value: object) -> Rig:
    _instance(name, value, (Rig, str, os.PathLike), "a Rig, a bundled rig's name or a rig file")
    return load_rig(value)  # type: ignore[arg-type]


def _signal(name: str, value: ArrayLike) -> np.ndarray:
    """One signal: a 1-D array of finite real numbers."""
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise InputError(
            f"{name}: must be an array of real numbers, got dtype {a.dtype} ({type(value).__name__})"
        )
    if a.ndim != 1:
        hint = f" (e.g. {name}[:, 0])" if a.ndim == 2 and 1 in a.shape else ""
        raise InputError(
            f"{name}: must be a 1-D array (one signal), got shape {a.shape}{hint}; forcetune"
            " does not reshape arrays"
        )
    a = a.astype(float, copy=False)
    bad = ~np.isfinite(a)
    if bad.any():
        nan, inf = int(np.isnan(a).sum()), int(np.isinf(a).sum())
        what = " and ".join(f"{n} {w}" for n, w in ((nan, "NaN"), (inf, "inf")) if n)
        raise InputError(
            f"{name}: must be finite, holds {what} sample{'s' if nan + inf > 1 else ''} (first"
            f" at index {int(np.argmax(bad))}); forcetune does not fill gaps"
        )
    return a


# -- the steps -----------------------------------------------------------------------------


design_excitation = api_function(
    "excite",
    name="design_excitation",
    checks={
        "sample_rate_hz": lambda n, v: _number(n, v, positive=True),
        "period_s": lambda n, v: _number(n, v, positive=True, optional=True),
        "band_hz": lambda n, v: _band(n, v, optional=False),
        "peak": lambda n, v: _number(n, v, positive=True, optional=True),
        "rms": lambda n, v: _number(n, v, positive=True, optional=True),
        "periods": lambda n, v: _count(n, v, 1),
        "transient_periods": lambda n, v: _count(n, v, 1),
        "starts": lambda n, v: _count(n, v, 1),
        "seed": lambda n, v: _count(n, v, 0),
        "kind": lambda n, v: _choice(n, v, MODES),
        "grid": lambda n, v: _choice(n, v, GRIDS),
        "phase_method": lambda n, v: _choice(n, v, PHASE_METHODS),
    },
)(design_multisine)
"""A crest-factor-minimised multisine: :func:`forcetune.excitation.design_multisine`,
with its keyword-only parameters, in this module's words."""


def _coefficients(name: str, value: object) -> None:
    from forcetune.compensator.coefficients import Coefficients

    if value is not None:
        _instance(name, value, (Coefficients,), "Coefficients (tuned.coefficients)")


def _excitation(name: str, value: object) -> None:
    if not isinstance(value, Multisine):
        _signal(name, value)  # type: ignore[arg-type]


simulate = api_function(
    "simulate",
    name="simulate",
    checks={
        "rig": _rig,
        "excitation": _excitation,
        "mode": lambda n, v: _choice(n, v, MODES),
        "coefficients": _coefficients,
        "seed": lambda n, v: None if v is None else _count(n, v, 0),
        "substeps": lambda n, v: None if v is None else _count(n, v, 1),
        "start_time_ns": lambda n, v: None if v is None else _count(n, v, 0),
    },
)(simulate_rig)
"""Play an excitation on the rig simulator: :func:`forcetune.simulator.simulate`, with
its keyword-only parameters, in this module's words (``.log`` of the result is a
:class:`~forcetune.logs.Log`)."""


@api_function("simulate")
def log_from_arrays(
    sample_rate_hz: float,
    *,
    x_cmd: ArrayLike | None = None,
    x_p: ArrayLike | None = None,
    f: ArrayLike | None = None,
    x_st: ArrayLike | None = None,
    f_des: ArrayLike | None = None,
    u: ArrayLike | None = None,
    dp: ArrayLike | None = None,
    t0_s: float = 0.0,
    excitation: Multisine | None = None,
    mode: str = "position",
) -> Log:
    """A :class:`~forcetune.logs.Log` of uniformly sampled arrays (one clock, SI units).

    Parameters
    ----------
    sample_rate_hz : float
        The common rate, Hz.
    x_cmd, x_p, f, x_st, f_des, u, dp : array_like, shape (n,), optional
        The signals: position command (m), piston displacement (m), load cell (N),
        structure displacement (m), desired force (N), valve command (V), differential
        pressure (Pa).  Each a 1-D array of finite numbers, all of one length; an
        ``(n, 1)`` column or a 2-D array is refused, not reshaped.
    t0_s : float
        Time of the first sample, s.
    excitation : Multisine, optional
        The excitation that was played (identification can also be given it directly).
    mode : {"position", "force"}
        What the rig ran.

    Returns
    -------
    Log
    """
    fs = _number("sample_rate_hz", sample_rate_hz, positive=True)
    t0 = _number("t0_s", t0_s)
    _choice("mode", mode, MODES)
    given = {"x_cmd": x_cmd, "x_p": x_p, "f": f, "x_st": x_st, "f_des": f_des, "u": u, "dp": dp}
    arrays = {k: _signal(k, v) for k, v in given.items() if v is not None}
    if not arrays:
        raise InputError(f"no signal given: pass one or more of {', '.join(UNITS)} as arrays")
    lengths = {k: v.size for k, v in arrays.items()}
    if len(set(lengths.values())) != 1:
        said = ", ".join(f"{k}: {n}" for k, n in lengths.items())
        raise InputError(f"the signals differ in length ({said} samples): one clock, one length")
    if excitation is not None:
        _instance("excitation", excitation, (Multisine,), "a Multisine (design_excitation)")
    t0_ns = round(t0 * 1e9)
    signals = {k: Signal(k, v, fs, t0_ns, UNITS[k]) for k, v in arrays.items()}
    metadata = {"mode": mode, "sample_rate_hz": repr(fs)}
    attachments = {}
    if excitation is not None:
        from forcetune.logs import EXCITATION_ATTACHMENT

        attachments[EXCITATION_ATTACHMENT] = excitation.to_json().encode()
    return Log(signals, metadata=metadata, attachments=attachments, source="arrays")


@api_function("identify", warnings_of=lambda model: model.warnings)
def identify(
    logs: Log | str | os.PathLike[str] | Sequence[Log | str | os.PathLike[str]],
    *,
    excitation: Multisine | None = None,
    band_hz: tuple[float, float] | None = None,
    dynamic: bool = True,
    rig: RigLike | None = None,
    channel_map: str | os.PathLike[str] | None = None,
) -> IdentifiedModel:
    """Identify inner loop, structure and ``k_lc`` from logged multisine tests.

    Parameters
    ----------
    logs : Log, path-like, or a sequence of them
        Logs (:func:`log_from_arrays`, :func:`forcetune.logs.open_log`) or log files;
        several are fitted together.
    excitation : Multisine, optional
        The excitation played (default each log's attachment).
    band_hz : (float, float), optional
        Band of the fits, Hz (default every excited line).
    dynamic : bool
        Also fit the delay with low-order dynamics and the actuator's physical model.
    rig : Rig, str or path-like, optional
        Rig the identified structure and ``k_lc`` must agree with.
    channel_map : path-like, optional
        Channel map for log files of other loggers.

    Returns
    -------
    IdentifiedModel
        Its ``warnings`` are also issued (:class:`~forcetune.errors.DataQualityWarning`).
    """
    if excitation is not None:
        _instance("excitation", excitation, (Multisine,), "a Multisine (design_excitation)")
    _band("band_hz", band_hz)
    items = [logs] if isinstance(logs, Log | str | os.PathLike) else logs
    if not isinstance(items, Sequence) or not items:
        raise InputError(f"logs={logs!r}: must be a Log, a log file, or a non-empty list of them")
    for i, lg in enumerate(items):
        _instance(f"logs[{i}]", lg, (Log, str, os.PathLike), "a Log or a log file")
    opened = [lg if isinstance(lg, Log) else open_log(lg) for lg in items]
    result = identify_logs(
        opened, excitation=excitation, band_hz=band_hz, dynamic=dynamic,
        rig=None if rig is None else _rig("rig", rig), channel_map=channel_map,
    )  # fmt: skip
    return result.model


@api_function("tune", warnings_of=lambda tuned: tuned.warnings, options=TuneOptions)
def tune(
    model: IdentifiedModel | str | os.PathLike[str],
    options: TuneOptions | None = None,
    *,
    rig: RigLike | None = None,
    excitation: Multisine | None = None,
    force: bool = False,
) -> TuneResult:
    """Design and check the compensator (:func:`forcetune.compensator.design.design`).

    Parameters
    ----------
    model : IdentifiedModel or path-like
        The identified model (or its file).
    options : TuneOptions, optional
        Everything the design takes (rate ``sample_rate_hz``, band, form, specs, drift,
        limits, Monte Carlo draws); default :class:`TuneOptions`'s defaults.
    rig : Rig, str or path-like, optional
        The rig: its outer rate, limits, inner rate and valve bandwidth.
    excitation : Multisine, optional
        Force excitation whose stroke and velocity are checked.
    force : bool
        Return a design that fails a check (with warnings) instead of refusing it.

    Returns
    -------
    TuneResult
        ``tuned.coefficients`` the filters; its ``warnings`` are also issued
        (:class:`~forcetune.errors.RobustnessWarning`, ``LimitsWarning``).
    """
    if not isinstance(model, IdentifiedModel):
        _instance("model", model, (str, os.PathLike), "an IdentifiedModel or a model file")
    if options is not None:
        _instance("options", options, (TuneOptions,), "a TuneOptions")
    if excitation is not None:
        _instance("excitation", excitation, (Multisine,), "a Multisine (design_excitation)")
    _instance("force", force, (bool,), "True or False")
    the_rig = None if rig is None else _rig("rig", rig)
    if not isinstance(model, IdentifiedModel):
        model = load_model(model)
    return design(model, options, rig=the_rig, excitation=excitation, force=force)


verify = api_function(
    "verify",
    name="verify",
    warnings_of=lambda result: result.warnings,
    checks={
        "rig": _rig,
        "band_hz": _band,
        "peak_force": lambda n, v: _number(n, v, positive=True, optional=True),
        "periods": lambda n, v: _count(n, v, 1),
        "transient_periods": lambda n, v: _count(n, v, 1),
        "perturb": lambda n, v: _count(n, v, 0),
        "seed": lambda n, v: _count(n, v, 0),
    },
)(verify_compensator)
"""Force tests of a compensator on the rig simulator: :func:`forcetune.pipeline.verify.verify`
(nothing is written unless ``out_dir`` is given); its ``warnings`` are also issued."""
# ``forcetune.verify`` is this function (forcetune/__init__.py), and the subpackage of the
# same name stays importable: ``import forcetune.verify.check as check`` finds the
# submodule by the ``__name__`` of what ``forcetune.verify`` is, as for a package.
verify.__name__ = "forcetune.verify"


__all__ = [
    "MODES",
    "UNITS",
    "RigLike",
    "design_excitation",
    "identify",
    "log_from_arrays",
    "simulate",
    "tune",
    "verify",
]
