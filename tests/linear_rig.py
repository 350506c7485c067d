"""The paper rig's linear physics (physics.md sections 2-3), for tests of tune.

The rig is the bundled ``paper-case1`` / ``paper-case2`` rig file and its six-state plant
``(x_p, v_p, P, x_v, x_st, v_st)`` is the simulator's (:func:`forcetune.simulator.plant.
plant_model`); what is added here is the *continuous* inner loop of physics.md's
reference numbers: a proportional controller of 1500 V/m on ``x_cmd - x_p`` with an exact
1 ms transport delay ``exp(-s T)``, no sampling.  (The simulator runs that controller at
4096 Hz with a 4-sample delay and a zero-order hold from the 1024 Hz outer loop; its
inner-loop FRF, :func:`forcetune.simulator.response.inner_loop_frf`, is what the
end-to-end tests use.)  :func:`identified_model` wraps the true parameters and an
inner-loop FRF into the ``IdentifiedModel`` that identification would produce from a
noise-free test, with the least-squares delay fit of the inner-loop phase.
"""

from __future__ import annotations

import functools
import math

import control
import numpy as np

from forcetune.rig import Rig, load_rig
from forcetune.simulator.plant import X_P, X_ST, plant_model
from forcetune.sysid.model import (
    FRF,
    ComplianceModel,
    IdentifiedModel,
    InnerLoopModel,
    StructureModel,
)


@functools.cache
def rig(case: int) -> Rig:
    """The bundled paper rig of a damping case (1: zeta 0.01, 2: zeta 0.17)."""
    return load_rig(f"paper-case{case}")


_R = rig(1)
KP = _R.controller.kp  # V/m
TRANSPORT_DELAY = 1e-3  # s, physics.md's continuous reference (the simulator: 4/4096 s)
M_ST = _R.structure.m_st  # kg
K_ST = _R.structure.k_st  # N/m
K_LC = _R.compliance.k_lc  # N/m
ZETA = {1: 0.01, 2: 0.17}
#: Lines of an 8 s multisine period over 0.5-20 Hz (what excite's defaults give at 1024 Hz).
LINES_HZ = np.arange(4, 161) / 8.0


def c_st(case: int) -> float:
    """Structure damping of a case, N s/m."""
    return rig(case).structure.c_st


def plant(case: int) -> control.StateSpace:
    """The open-loop plant ``u -> (x_p, x_st)`` (physics.md eq. 4, linear, no friction)."""
    pm = plant_model(rig(case))
    c = np.vstack([np.eye(pm.n)[X_P], np.eye(pm.n)[X_ST]])
    return control.ss(pm.a, pm.b[:, :1], c, np.zeros((2, 1)))


def inner_loop(case: int, f_hz: np.ndarray) -> np.ndarray:
    """``x_p / x_cmd`` of the closed inner loop at ``f_hz`` (exact transport delay)."""
    f_hz = np.asarray(f_hz, dtype=float)
    resp = plant(case)(2j * np.pi * f_hz)  # shape (2, 1, F)
    g_p = resp[0, 0]
    c = KP * np.exp(-2j * np.pi * f_hz * TRANSPORT_DELAY)
    return c * g_p / (1 + c * g_p)


def structure_compliance(case: int, f_hz: np.ndarray, m=M_ST, c=None, k=K_ST) -> np.ndarray:
    """``S = x_st / f`` of the structure, m/N."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    c = c_st(case) if c is None else c
    return 1.0 / (m * s**2 + c * s + k)


def ls_delay(f_hz: np.ndarray, h: np.ndarray) -> float:
    """Least-squares phase-slope delay of ``h`` (through the origin), s."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    ph = np.unwrap(np.angle(h))
    return float(-np.sum(w * ph) / np.sum(w * w))


def identified_model(
    case: int,
    f_hz: np.ndarray = LINES_HZ,
    covariance: np.ndarray | None = None,
    inner_loop_h: np.ndarray | None = None,
    **overrides: float,
) -> IdentifiedModel:
    """The model identification would find on the noise-free linear rig.

    Parameters
    ----------
    case : {1, 2}
        Damping case.
    f_hz : ndarray
        Lines of the measured FRFs, Hz.
    covariance : ndarray, shape (5, 5), optional
        Joint covariance of ``(tau_s, m_st, c_st, k_st, k_lc)``; default a realistic
        diagonal one (0.01 ms, 0.2 % of m and k, 3 % of c, 0.2 % of k_lc).
    inner_loop_h : ndarray of complex, optional
        The measured inner-loop FRF at ``f_hz`` (default the continuous one of
        :func:`inner_loop`; e.g. the simulator's :func:`~forcetune.simulator.response.
        inner_loop_frf`).
    **overrides
        Replace ``tau_s``, ``m_st``, ``c_st``, ``k_st`` or ``k_lc`` of the model (the FRFs
        stay those of the true rig).
    """
    il_h = inner_loop(case, f_hz) if inner_loop_h is None else np.asarray(inner_loop_h)
    tau = ls_delay(f_hz, il_h)
    params = {"tau_s": tau, "m_st": M_ST, "c_st": c_st(case), "k_st": K_ST, "k_lc": K_LC}
    params.update(overrides)
    if covariance is None:
        std = np.array(
            [1e-5, 0.002 * M_ST, 0.03 * c_st(case), 0.002 * K_ST, 0.002 * K_LC], dtype=float
        )
        covariance = np.diag(std**2)
    band = (float(f_hz[0]), float(f_hz[-1]))
    s_h = structure_compliance(case, f_hz)
    zeros = np.zeros(len(f_hz))
    frf = {
        "inner_loop": FRF(f_hz, il_h, zeros, "x_cmd", "x_p", "m/m", np.ones(len(f_hz)), 4),
        "structure": FRF(f_hz, s_h, zeros, "f", "x_st", "m/N", np.ones(len(f_hz)), 4),
        "compliance": FRF(
            f_hz, np.full(len(f_hz), K_LC + 0j), zeros, "x_p-x_st", "f", "N/m", None, 4
        ),
    }
    cov = np.asarray(covariance, dtype=float)
    return IdentifiedModel(
        inner_loop=InnerLoopModel(
            kind="delay",
            tau_s=params["tau_s"],
            tau_std_s=math.sqrt(cov[0, 0]),
            gain=1.0,
            gain_std=0.0,
            band_hz=band,
            residual=float(
                np.sqrt(np.mean(np.abs(il_h * np.exp(2j * np.pi * f_hz * tau) - 1) ** 2))
            ),
        ),
        structure=StructureModel(
            params["m_st"], params["c_st"], params["k_st"], cov[1:4, 1:4], band, 0.0
        ),
        compliance=ComplianceModel(params["k_lc"], math.sqrt(cov[4, 4]), band, 0.0),
        covariance=cov,
        frf=frf,
        provenance={"rig": f"paper-case{case} (linear physics)", "sample_rate_hz": 1024.0},
    )


class DF2T:
    """Direct form II transposed filter stepped one sample at a time (test reference)."""

    def __init__(self, num: np.ndarray, den: np.ndarray):
        n = max(len(num), len(den))
        self.b = np.pad(np.asarray(num, float), (0, n - len(num))) / den[0]
        self.a = np.pad(np.asarray(den, float), (0, n - len(den))) / den[0]
        self.z = np.zeros(n - 1)

    def peek(self) -> float:
        """Output for a zero input now (the output when ``b[0] == 0``)."""
        return float(self.z[0]) if self.z.size else 0.0

    def step(self, x: float) -> float:
        y = self.b[0] * x + (self.z[0] if self.z.size else 0.0)
        if self.z.size:
            self.z[:-1] = self.z[1:] + self.b[1:-1] * x - self.a[1:-1] * y
            self.z[-1] = self.b[-1] * x - self.a[-1] * y
        return float(y)


def simulate_force_loop(coefficients, il_num, il_den, p_num, p_den, k_lc, f_des):
    """Run a coefficient file against a discrete linear rig, sample by sample.

    ``x_p = IL(z) x_cmd`` (``IL`` must have no feedthrough), ``x_st = P(z) x_p``,
    ``x_cmd = G_r f_des + G_y x_st`` with both filters run by ``scipy``-style direct form
    from the file's ``num``/``den``; returns the force ``k_lc (x_p - x_st)``.
    """
    assert abs(il_num[0]) == 0.0, "the inner loop must delay by at least one sample"
    g_r = DF2T(coefficients.g_r.num, coefficients.g_r.den)
    g_y = DF2T(coefficients.g_y.num, coefficients.g_y.den)
    il = DF2T(il_num, il_den)
    p = DF2T(p_num, p_den)
    f = np.empty(len(f_des))
    for k, fd in enumerate(f_des):
        x_p = il.peek()
        x_st = p.step(x_p)
        x_cmd = g_r.step(fd) + g_y.step(x_st)
        il.step(x_cmd)
        f[k] = k_lc * (x_p - x_st)
    return f


def inner_loop_relation(h: np.ndarray, f_hz: np.ndarray, relative_std: float, seed: int = 0):
    """An inner-loop FRF ``h`` at ``f_hz`` as the relation the sysid fits take: eight
    "periods" of a unit command, the response with complex noise of ``relative_std``
    (relative to ``|h|``, in the period average) per line."""
    from forcetune.sysid.relation import RelationData

    f_hz = np.asarray(f_hz, dtype=float)
    periods = 8
    rng = np.random.default_rng(seed)
    u = np.ones((periods, f_hz.size), dtype=complex)
    noise = rng.standard_normal((periods, f_hz.size)) + 1j * rng.standard_normal(
        (periods, f_hz.size)
    )
    y = np.asarray(h)[None, :] * (1 + relative_std * math.sqrt(periods / 2) * noise)
    return [RelationData(2j * np.pi * f_hz, u, y, np.arange(f_hz.size), "inner_loop")]


def simulated_model(
    rig_or_name: Rig | str, f_hz: np.ndarray = LINES_HZ, relative_std: float = 1e-4
) -> IdentifiedModel:
    """What identification finds on a simulated rig without noise: its true structure and
    compliance, and the simulator's own inner-loop FRF at the lines (4096 or 8192 Hz PID,
    transport delay, hold from the outer rate), with a standard deviation of
    ``relative_std`` per line (what a quiet test measures) and the delay-rational fit.
    """
    from forcetune.simulator.response import inner_loop_frf, true_parameters
    from forcetune.sysid.inner_loop import LoadResonance, fit_delay_rational, fit_pure_delay

    r = load_rig(rig_or_name) if not isinstance(rig_or_name, Rig) else rig_or_name
    il_h = inner_loop_frf(r, f_hz)
    st = r.structure
    truth = true_parameters(r, f_hz)
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    band = (float(f_hz[0]), float(f_hz[-1]))
    std = relative_std * np.abs(il_h)
    data = inner_loop_relation(il_h, f_hz, relative_std)
    pure = fit_pure_delay(data)
    structure = StructureModel(st.m_st, st.c_st, st.k_st, np.zeros((3, 3)), band)
    load = LoadResonance.of(structure, r.compliance.k_lc)
    dyn = fit_delay_rational(data, pure, transient_degree=-1, load=load)
    cov = np.diag(
        np.array(
            [
                max(pure.model.tau_std_s, 1e-6),
                2e-3 * st.m_st,
                0.03 * st.c_st,
                2e-3 * st.k_st,
                2e-3 * r.compliance.k_lc,
            ]
        )
        ** 2
    )
    zeros = np.zeros(f_hz.size)
    frf = {
        "inner_loop": FRF(f_hz, il_h, std, "x_cmd", "x_p", "m/m", np.ones(f_hz.size), 4),
        "structure": FRF(
            f_hz,
            1 / (st.m_st * s**2 + st.c_st * s + st.k_st),
            zeros,
            "f",
            "x_st",
            "m/N",
            np.ones(f_hz.size),
            4,
        ),
        "compliance": FRF(
            f_hz,
            np.full(f_hz.size, r.compliance.k_lc + 0j),
            zeros,
            "x_p-x_st",
            "f",
            "N/m",
            None,
            4,
        ),
    }
    return IdentifiedModel(
        inner_loop=pure.model,
        structure=StructureModel(st.m_st, st.c_st, st.k_st, cov[1:4, 1:4], band, 0.0),
        compliance=ComplianceModel(r.compliance.k_lc, math.sqrt(cov[4, 4]), band, 0.0),
        inner_loop_dynamic=None if dyn is None else dyn.model,
        covariance=cov,
        frf=frf,
        provenance={
            "rig": f"{r.name} (simulated, no noise)",
            "sample_rate_hz": 1024.0,
            "truth": truth,
        },
    )
