"""Linear mode: the plant integrated exactly, one matrix-vector product per outer sample.

The inner loop over one outer sample is the exact linear map of
:func:`forcetune.simulator.inner_loop.lift` (zero-order-hold plant, discrete PID(F),
transport delay, command held for the ``R`` inner samples).  In position mode the command
is known in advance and the run is a plain linear recursion; in force mode the
compensator closes the outer loop on the quantised, noisy ``x_st`` one sample at a time.

A run is simulated a piece at a time (:func:`position_pieces`, :func:`force_pieces`:
the state, and the compensator's, carry over from one piece to the next), so a long run
never holds more than a piece; every product over many samples is taken over the same
blocks of :data:`CHUNK` samples whatever the pieces, so the result does not depend on
them.  :func:`run_position` and :func:`run_force` run it as one piece.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from forcetune.compensator import CompensatorFilter
from forcetune.rig import Rig
from forcetune.simulator.force_command import GIVEN_FORCE, ForceCommand
from forcetune.simulator.inner_loop import LiftedLoop
from forcetune.simulator.sensors import ScalarAdc, SensorNoise, adc
from forcetune.simulator.trajectory import OUTPUTS, Trajectory, tripped

#: Outer samples per block between interlock checks in position mode, and per block of
#: the products over many samples; pieces must start at a multiple of it.
CHUNK = 1024

#: A piece of a run: the drive (``x_cmd`` or ``f_des``) and the sensor noise of its samples.
Piece = tuple[np.ndarray, SensorNoise]


def _outputs(lifted: LiftedLoop, z: np.ndarray, x_cmd: np.ndarray, w0: np.ndarray) -> dict:
    rows = np.vstack([lifted.output(name) for name in OUTPUTS])
    with np.errstate(over="ignore", invalid="ignore"):
        y = np.vstack([z[a : a + CHUNK] @ rows.T for a in range(0, max(1, len(z)), CHUNK)])
    out = {name: y[:, i] for i, name in enumerate(OUTPUTS)}
    d_r, d_w = lifted.inner.u_feedthrough
    if d_r or d_w:
        out["u"] = out["u"] + d_r * x_cmd + d_w * w0
    return out


def _trajectory(
    lifted: LiftedLoop,
    z_all: np.ndarray,
    x_cmd: np.ndarray,
    noise: SensorNoise,
    stopped: int | None,
    done: int,
) -> Trajectory:
    """The trajectory of a piece (up to the sample where the interlock tripped, if it
    did, ``stopped`` samples in; ``done`` samples of the run before the piece)."""
    m = x_cmd.size if stopped is None else stopped + 1
    traj = Trajectory(x_cmd[:m].copy(), _outputs(lifted, z_all[:m], x_cmd[:m], noise.x_p[:m, 0]))
    traj.stopped_at = None if stopped is None else done + stopped
    return traj


def run_position(rig: Rig, lifted: LiftedLoop, x_cmd: np.ndarray, noise: SensorNoise) -> Trajectory:
    """Linear position-mode run: ``x_cmd`` (m, at the outer rate) drives the inner loop.

    The run stops at the first outer sample whose measured ``x_p`` is beyond the stroke
    limit; since the loop is causal, that is what a rig interlock checking every logged
    sample does.
    """
    (traj,) = position_pieces(rig, lifted, [(x_cmd, noise)])
    return traj


def position_pieces(rig: Rig, lifted: LiftedLoop, pieces: Iterable[Piece]) -> Iterator[Trajectory]:
    """:func:`run_position` a piece at a time.

    Parameters
    ----------
    rig : Rig
    lifted : LiftedLoop
    pieces : iterable of (ndarray, SensorNoise)
        The command (m) and noise of consecutive pieces of the run; every piece but the
        last a multiple of :data:`CHUNK` samples long.

    Yields
    ------
    Trajectory
        Of each piece; ``stopped_at`` counts from the run's first sample.  After a piece
        in which the interlock tripped (it ends at that sample), nothing more.
    """
    nz = lifted.a.shape[0]
    a_t = lifted.a.T.copy()
    z = np.zeros(nz)
    stroke = rig.limits.stroke
    row = lifted.output("meas_x_p")
    done = 0
    for x_cmd, noise in pieces:
        n = x_cmd.size
        z_all = np.empty((n, nz))
        stopped = None
        with np.errstate(over="ignore", invalid="ignore"):
            for start in range(0, n, CHUNK):
                stop = min(n, start + CHUNK)
                drive = (
                    np.outer(x_cmd[start:stop], lifted.b_r) + noise.x_p[start:stop] @ lifted.b_w.T
                )
                for k in range(stop - start):
                    z_all[start + k] = z
                    z = z @ a_t + drive[k]
                xp = adc(z_all[start:stop] @ row + noise.x_p[start:stop, 0], rig.sensors.x_p)
                hit = tripped(xp, stroke)
                if hit is not None:
                    stopped = start + hit
                    break
        yield _trajectory(lifted, z_all, x_cmd, noise, stopped, done)
        if stopped is not None:
            return
        done += n


def run_force(
    rig: Rig,
    lifted: LiftedLoop,
    f_des: np.ndarray,
    compensator: CompensatorFilter,
    noise: SensorNoise,
    command: ForceCommand = GIVEN_FORCE,
) -> Trajectory:
    """Linear force-mode run: ``x_cmd[k] = G_r f_des[k] + G_y x_st_measured[k]`` (``+ G_f
    f_measured[k]`` with force feedback).

    The compensator sees ``x_st`` (and ``f``) as logged (noise and ADC included) at the
    same outer sample; the command it computes is applied from that sample on.  With a
    ``command`` (:mod:`forcetune.simulator.force_command`), ``f_des[k]`` is what it returns
    from the drive sample and the measured signals of that sample (a hybrid test).
    """
    (traj,) = force_pieces(rig, lifted, [(f_des, noise)], compensator, command)
    return traj


def force_pieces(
    rig: Rig,
    lifted: LiftedLoop,
    pieces: Iterable[Piece],
    compensator: CompensatorFilter,
    command: ForceCommand = GIVEN_FORCE,
) -> Iterator[Trajectory]:
    """:func:`run_force` a piece at a time (``pieces`` as for :func:`position_pieces`,
    with the drive of ``command``, by default ``f_des`` in N; the compensator's and the
    command's states carry over)."""
    nz = lifted.a.shape[0]
    a_t = lifted.a.T.copy()
    b_r = lifted.b_r
    row_xp = lifted.output("meas_x_p")
    row_xst = lifted.output("meas_x_st")
    row_f = lifted.output("meas_f")
    adc_xp, adc_xst = ScalarAdc(rig.sensors.x_p), ScalarAdc(rig.sensors.x_st)
    adc_f = ScalarAdc(rig.sensors.f)
    feedback = compensator.force_feedback
    measure_f = feedback or command.uses_force
    stroke = rig.limits.stroke
    step = compensator.step
    z = np.zeros(nz)
    done = 0
    for given, noise in pieces:
        n = given.size
        z_all = np.empty((n, nz))
        x_cmd = np.zeros(n)
        f_des = np.zeros(n)
        drive = np.vstack(
            [noise.x_p[a : a + CHUNK] @ lifted.b_w.T for a in range(0, max(1, n), CHUNK)]
        )
        w_xp = noise.x_p[:, 0].tolist()
        w_xst = noise.x_st.tolist()
        w_f = noise.f.tolist()
        given_l = given.tolist()
        stopped = None
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(n):
                z_all[k] = z
                xp = adc_xp(float(row_xp @ z) + w_xp[k])
                xst = adc_xst(float(row_xst @ z) + w_xst[k])
                fm = adc_f(float(row_f @ z) + w_f[k]) if measure_f else 0.0
                fd = command(given_l[k], xst, fm)
                f_des[k] = fd
                x = step(fd, xst, fm) if feedback else step(fd, xst)
                x_cmd[k] = x
                if not abs(xp) <= stroke:
                    stopped = k
                    break
                z = z @ a_t + b_r * x + drive[k]
        traj = _trajectory(lifted, z_all, x_cmd, noise, stopped, done)
        traj.f_des = f_des[: traj.n].copy()
        yield traj
        if stopped is not None:
            return
        done += n
