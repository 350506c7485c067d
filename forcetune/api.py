"""The main steps for notebooks and scripts, on plain data (arrays and dataclasses).

Everything here is a thin, documented entry to a function of the domain packages; nothing
is written to disk.  The shortest session::

    import forcetune as ft

    exc = ft.design_excitation(band_hz=(0.5, 20.0), peak=0.002)     # a Multisine
    run = ft.simulate("peaking-loop", exc, seed=1)                   # or your rig's arrays:
    log = ft.log_from_arrays(1024.0, x_cmd=..., x_p=..., f=..., x_st=...)
    model = ft.identify(run.log, excitation=exc)                     # an IdentifiedModel
    tuned = ft.tune(model, rig="peaking-loop")                       # a TuneResult
    g_r, g_y = tuned.coefficients.to_control()                       # python-control objects
    il = model.inner_loop_dynamic.to_control()                       # continuous, Pade delay
    il2 = model.actuator.inner_loop(f_hz, model.structure, 2 * model.compliance.k_lc)
                                                                     # the loop on another spring

All of them raise :class:`~forcetune.errors.InputError` for input they cannot use, and
``tune`` raises :class:`~forcetune.errors.Refused` for an unstable, over-stroke or off-spec
design unless ``force=True`` (see :func:`forcetune.compensator.design.design`).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from forcetune.errors import InputError

#: Units of the signals :func:`log_from_arrays` takes.
UNITS = {"x_cmd": "m", "x_p": "m", "f": "N", "x_st": "m", "f_des": "N", "u": "V", "dp": "Pa"}


def design_excitation(**options: Any):
    """A crest-factor-minimised multisine (:func:`forcetune.excitation.design_multisine`)."""
    from forcetune.excitation import design_multisine

    return design_multisine(**options)


def simulate(rig: Any, excitation: Any, **options: Any):
    """Play an excitation on the rig simulator (:func:`forcetune.simulator.simulate`).

    Returns the simulation result; its ``.log`` is a :class:`~forcetune.logs.Log`.
    """
    from forcetune.rig import load_rig
    from forcetune.simulator import simulate as run

    return run(load_rig(rig), excitation, **options)


def log_from_arrays(
    sample_rate_hz: float,
    *,
    t0_s: float = 0.0,
    excitation: Any | None = None,
    mode: str = "position",
    **signals: np.ndarray,
):
    """A :class:`~forcetune.logs.Log` of uniformly sampled arrays (one clock, SI units).

    Parameters
    ----------
    sample_rate_hz : float
        The common rate, Hz.
    t0_s : float
        Time of the first sample, s.
    excitation : Multisine, optional
        The excitation that was played (identification can also be given it directly).
    mode : {"position", "force"}
        What the rig ran.
    **signals : ndarray
        ``x_cmd``, ``x_p``, ``f``, ``x_st`` (and ``f_des``, ``u``, ``dp``), equal lengths.
    """
    from forcetune.logs import Log, Signal

    if not (np.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise InputError(f"sample rate must be positive, got {sample_rate_hz!r} Hz")
    unknown = sorted(set(signals) - set(UNITS))
    if unknown:
        raise InputError(f"unknown signal(s) {', '.join(unknown)}; known: {', '.join(UNITS)}")
    if not signals:
        raise InputError("no signals given")
    lengths = {k: np.asarray(v).size for k, v in signals.items()}
    if len(set(lengths.values())) != 1:
        raise InputError(f"the signals differ in length: {lengths}")
    t0_ns = round(t0_s * 1e9)
    sig = {
        k: Signal(k, np.asarray(v, dtype=float).ravel(), float(sample_rate_hz), t0_ns, UNITS[k])
        for k, v in signals.items()
    }
    metadata = {"mode": mode, "sample_rate_hz": repr(float(sample_rate_hz))}
    attachments = {}
    if excitation is not None:
        from forcetune.logs import EXCITATION_ATTACHMENT

        attachments[EXCITATION_ATTACHMENT] = excitation.to_json().encode()
    return Log(sig, metadata=metadata, attachments=attachments, source="arrays")


def identify(logs: Any, *, excitation: Any | None = None, **options: Any):
    """Identify inner loop, structure and ``k_lc`` from logged multisine tests.

    Parameters
    ----------
    logs : Log, path, or a sequence of them
        Logs (:func:`log_from_arrays`, :func:`forcetune.logs.open_log`) or log files.
    excitation : Multisine, optional
        The excitation played (default each log's attachment).
    **options
        ``band_hz``, ``dynamic`` (:func:`forcetune.pipeline.identify.identify`).

    Returns
    -------
    IdentifiedModel
    """
    from forcetune.logs import Log, open_log
    from forcetune.pipeline.identify import identify as run

    if isinstance(logs, Log | str | os.PathLike):
        logs = [logs]
    logs = [lg if isinstance(lg, Log) else open_log(lg) for lg in logs]
    return run(logs, excitation=excitation, **options).model


def tune(
    model: Any,
    options: Any = None,
    *,
    rig: Any = None,
    excitation: Any = None,
    force: bool = False,
):
    """Design and check the compensator (:func:`forcetune.compensator.design.design`).

    ``model`` is an :class:`~forcetune.sysid.model.IdentifiedModel` or a model file;
    ``options`` a :class:`~forcetune.compensator.options.TuneOptions`.
    """
    from forcetune.compensator.design import design
    from forcetune.sysid.model import IdentifiedModel, load_model

    if not isinstance(model, IdentifiedModel):
        model = load_model(model)
    return design(model, options, rig=rig, excitation=excitation, force=force)


def verify(coefficients: Any, rig: Any, **options: Any):
    """Force tests of a compensator on the rig simulator (:func:`forcetune.pipeline.verify.verify`)."""
    from forcetune.pipeline.verify import verify as run

    return run(coefficients, rig, **options)


__all__ = ["design_excitation", "identify", "log_from_arrays", "simulate", "tune", "verify"]
