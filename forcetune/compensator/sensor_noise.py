"""What the sensors' own noise does through a compensator: the command and piston motion
that the measured ``x_st`` and load cell alone make the actuator run.

The compensator feeds back ``x_st`` (``G_y``) and, with force feedback, the load cell
(``G_f``); their white noise (the rig file's ``noise_rms`` and the ADC's quantisation,
``q^2 / 12``, sampled at the controller rate ``fs``: one-sided density ``sigma^2 / (fs / 2)``
up to Nyquist) reaches the command through the closed loop,
``x_cmd = (G_y n_x + G_f n_f) / (1 + L)`` with ``1 + L = 1 - G_y H_x - G_f H_f``, and the
piston through the inner loop, ``x_p = IL x_cmd``.  The RMS of each is the square root of
its density integrated over the design grid (the measured inner loop in the band, the
reference model above it, to 0.98 Nyquist).  A noise gain of 10 (tune's limit) is harmless
with a quiet load cell and a stiff spring, and drives the valve into saturation with a
noisy one on a soft spring: the gains are relative, these figures are not.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.integrate import trapezoid

from forcetune.compensator.coefficients import Coefficients
from forcetune.compensator.plant_set import PlantSet
from forcetune.rig import Rig

#: How many RMS the noise's peaks are taken to reach (Gaussian: exceeded 0.3 % of samples).
PEAK_FACTOR = 3.0


def sensor_sigma(rig: Rig, name: str) -> float:
    """RMS of one sensor's white noise per sample, its ADC's quantisation included (the
    channel's unit)."""
    s = rig.sensors.channels()[name]
    return math.sqrt(s.noise_rms**2 + s.quantum**2 / 12.0)


@dataclass(frozen=True)
class CommandNoise:
    """The command and piston motion the sensors' noise alone makes, on the identified rig.

    Attributes
    ----------
    x_st_noise_rms, f_noise_rms : float
        The sensors' noise per sample (m, N), ADC quantisation included.
    x_cmd_rms : float
        Of the command, m.
    stroke_rms : float
        Of the piston, m.
    velocity_rms : float
        Of the piston, m/s.
    stroke_limit, velocity_limit : float or None
        The rig's (m, m/s).
    """

    x_st_noise_rms: float
    f_noise_rms: float
    x_cmd_rms: float
    stroke_rms: float
    velocity_rms: float
    stroke_limit: float | None
    velocity_limit: float | None

    def uses(self) -> dict[str, float]:
        """Fraction of each limit the noise's peaks (:data:`PEAK_FACTOR` RMS) use."""
        out = {}
        if self.stroke_limit:
            out["stroke"] = PEAK_FACTOR * self.stroke_rms / self.stroke_limit
        if self.velocity_limit:
            out["velocity"] = PEAK_FACTOR * self.velocity_rms / self.velocity_limit
        return out

    def describe(self) -> str:
        """One line: what the sensors' noise makes the piston do, against the limits."""
        text = (
            f"the sensors' noise alone (x_st {1e6 * self.x_st_noise_rms:.3g} um RMS, load cell"
            f" {self.f_noise_rms:.3g} N RMS, rig file) moves the command by"
            f" {1e3 * self.x_cmd_rms:.3g} mm RMS through this compensator: the piston"
            f" {1e3 * self.stroke_rms:.3g} mm and {1e3 * self.velocity_rms:.3g} mm/s RMS"
        )
        uses = self.uses()
        if uses:
            text += " (" + ", ".join(
                f"{PEAK_FACTOR:g} RMS = {100 * u:.3g} % of the {name} limit"
                for name, u in uses.items()
            ) + ")"
        return text

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (SI units), with ``uses``."""
        return {**asdict(self), "uses": self.uses()}


def command_noise(
    coefficients: Coefficients,
    plants: PlantSet,
    rig: Rig,
    stroke_limit: float | None = None,
    velocity_limit: float | None = None,
) -> CommandNoise:
    """:class:`CommandNoise` of ``coefficients`` on the nominal rig of ``plants`` with the
    sensors of ``rig`` (see the module docstring)."""
    grid = plants.grid
    f = grid.f_hz
    _, g_y, g_f = coefficients.response(f)
    hx, hf = plants.x_st_per_x_cmd[0], plants.force_per_x_cmd[0]
    loop = 1.0 - g_y * hx - g_f * hf
    sx, sf = sensor_sigma(rig, "x_st"), sensor_sigma(rig, "f")
    density = 2.0 / coefficients.sample_rate_hz  # of unit white noise, per Hz
    x_cmd2 = (np.abs(g_y) ** 2 * sx**2 + np.abs(g_f) ** 2 * sf**2) / np.abs(loop) ** 2 * density
    x_p2 = np.abs(grid.inner_loop) ** 2 * x_cmd2
    v2 = (2 * np.pi * f) ** 2 * x_p2

    def rms(psd: np.ndarray) -> float:
        return float(math.sqrt(max(trapezoid(psd, f), 0.0)))

    return CommandNoise(sx, sf, rms(x_cmd2), rms(x_p2), rms(v2), stroke_limit, velocity_limit)
