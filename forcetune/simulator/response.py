"""Frequency responses of the linear simulated rig, as its logs measure them.

These are the simulator's own transfer functions at the outer (logging) rate, computed
from the exact lifted model; a multisine run in linear mode without noise reproduces them
at the excited lines.
"""

from __future__ import annotations

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.rig import Rig, load_rig
from forcetune.simulator.inner_loop import lifted_loop


def position_frf(rig: Rig | str, f_hz: np.ndarray, output: str = "x_p") -> np.ndarray:
    """Response of a logged channel to ``x_cmd`` in position mode, noise and ADC aside.

    Parameters
    ----------
    rig : Rig or str
    f_hz : ndarray
        Frequencies, Hz, below half the outer rate.
    output : str
        ``x_p``, ``x_st`` (m/m), ``f`` (N/m), ``dp`` (Pa/m), ``u`` (V/m), or
        ``meas_<channel>`` (after the conditioning filter).

    Returns
    -------
    ndarray of complex, same shape as ``f_hz``
    """
    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    f_hz = np.asarray(f_hz, dtype=float)
    if np.any(f_hz < 0) or np.any(f_hz >= rig.controller.outer_rate_hz / 2):
        raise ValueError("frequencies must lie between 0 and half the outer rate")
    lifted = lifted_loop(rig)
    return lifted.frequency_response(f_hz, output, rig.controller.outer_rate_hz).reshape(f_hz.shape)


def inner_loop_frf(rig: Rig | str, f_hz: np.ndarray) -> np.ndarray:
    """The inner loop ``x_p / x_cmd`` (measured channel, structure attached) at ``f_hz``."""
    return position_frf(rig, f_hz, "meas_x_p")


def force_frf(
    rig: Rig | str,
    coefficients: Coefficients,
    f_hz: np.ndarray,
    outputs: tuple[str, ...] = ("f",),
) -> dict[str, np.ndarray]:
    """Responses to ``f_des`` of a linear force-mode run, noise and ADC aside.

    The outer loop ``x_cmd = G_r f_des + G_y x_st (+ G_f f)`` runs on the measured ``x_st``
    (and ``f``, after their conditioning filters) at the outer rate, as in
    :func:`forcetune.simulator.linear.run_force`; with ``H_c`` the response of a channel
    to ``x_cmd`` (:func:`position_frf`)::

        x_cmd / f_des = G_r / (1 - G_y H_meas_x_st - G_f H_meas_f),
        c / f_des = H_c x_cmd / f_des.

    Parameters
    ----------
    rig : Rig or str
    coefficients : Coefficients
        The compensator; its rate must be the rig's outer rate.
    f_hz : ndarray
        Frequencies, Hz, below half the outer rate.
    outputs : tuple of str
        Channels: ``x_cmd`` (m/N), ``x_p``, ``x_st`` (m/N), ``f`` (N/N), ``u`` (V/N), ...
        (any name :func:`position_frf` takes).

    Returns
    -------
    dict of str to ndarray of complex, each the shape of ``f_hz``
    """
    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    fs = rig.controller.outer_rate_hz
    if abs(coefficients.sample_rate_hz - fs) > 1e-9 * fs:
        raise ValueError("the coefficients must run at the rig's outer rate")
    f_hz = np.asarray(f_hz, dtype=float)
    if np.any(f_hz < 0) or np.any(f_hz >= fs / 2):
        raise ValueError("frequencies must lie between 0 and half the outer rate")
    lifted = lifted_loop(rig)
    flat = f_hz.ravel()
    h_st = lifted.frequency_response(flat, "meas_x_st", fs)
    g_r, g_y, g_f = coefficients.response(flat)
    loop = 1.0 - g_y * h_st
    if coefficients.g_f is not None:
        loop = loop - g_f * lifted.frequency_response(flat, "meas_f", fs)
    x_cmd = g_r / loop
    out = {}
    for name in outputs:
        h = x_cmd if name == "x_cmd" else lifted.frequency_response(flat, name, fs) * x_cmd
        out[name] = h.reshape(f_hz.shape)
    return out


def force_loop_poles(rig: Rig | str, coefficients: Coefficients) -> np.ndarray:
    """Poles (z-plane, outer rate) of the linear force-mode loop with ``coefficients``.

    The lifted inner loop ``z[k+1] = A z[k] + b x_cmd[k]`` closed through ``G_y`` on the
    measured ``x_st`` (and ``G_f`` on the measured ``f``; :func:`force_frf`'s loop).  All
    inside the unit circle: the loop is stable and :func:`force_frf` is what a long run
    converges to.

    Returns
    -------
    ndarray of complex
    """
    from scipy.signal import tf2ss

    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    lifted = lifted_loop(rig)
    a, b = lifted.a, lifted.b_r
    paths = [(coefficients.g_y, lifted.output("meas_x_st"))]
    if coefficients.g_f is not None:
        paths.append((coefficients.g_f, lifted.output("meas_f")))
    blocks = []
    for tf, row in paths:
        n = max(tf.num.size, tf.den.size)
        # In powers of z^-1 padded to one length, num/den are also the coefficients in z.
        blocks.append(
            (*tf2ss(np.pad(tf.num, (0, n - tf.num.size)), np.pad(tf.den, (0, n - tf.den.size))), row)
        )
    sizes = [blk[0].shape[0] for blk in blocks]
    nz, total = a.shape[0], a.shape[0] + sum(sizes)
    m = np.zeros((total, total))
    m[:nz, :nz] = a
    i = nz
    for (a_q, b_q, c_q, d_q, row), nq in zip(blocks, sizes, strict=True):
        m[:nz, :nz] += np.outer(b, row) * float(d_q[0, 0])
        if nq:
            m[:nz, i : i + nq] = np.outer(b, c_q.ravel())
            m[i : i + nq, :nz] = np.outer(b_q.ravel(), row)
            m[i : i + nq, i : i + nq] = a_q
        i += nq
    return np.linalg.eigvals(m)


def true_parameters(rig: Rig | str, f_hz: np.ndarray) -> dict[str, float]:
    """What identification should find on this rig: its parameters, and the inner-loop delay.

    The structure and compliance come from the rig file.  The inner loop is not a pure
    delay, so ``tau_s`` has no value in the rig file: it is the same definition
    identification uses applied to the simulator's noise-free inner-loop FRF, the
    least-squares ``K exp(-s tau)`` over ``f_hz`` (uniform weights, as for a flat
    excitation).

    Parameters
    ----------
    rig : Rig or str
    f_hz : ndarray
        Excited lines, Hz.

    Returns
    -------
    dict
        ``tau_s`` (s), ``gain``, ``m_st`` (kg), ``c_st`` (N s/m), ``k_st`` (N/m),
        ``f_n_hz``, ``zeta``, ``k_lc`` (N/m).
    """
    from scipy.optimize import least_squares

    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    f = np.asarray(f_hz, dtype=float)
    il = inner_loop_frf(rig, f)
    w = 2 * np.pi * f

    def residual(p: np.ndarray) -> np.ndarray:
        r = p[0] * np.exp(-1j * w * p[1]) - il
        return np.concatenate([r.real, r.imag])

    gain, tau = least_squares(residual, [1.0, 6e-3], x_scale=[1.0, 1e-3]).x
    st = rig.structure
    return {
        "tau_s": float(tau),
        "gain": float(gain),
        "m_st": st.m_st,
        "c_st": st.c_st,
        "k_st": st.k_st,
        "f_n_hz": float(np.sqrt(st.k_st / st.m_st) / (2 * np.pi)),
        "zeta": float(st.c_st / (2 * np.sqrt(st.k_st * st.m_st))),
        "k_lc": rig.compliance.k_lc,
    }
