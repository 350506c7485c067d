"""Synthetic logs for the MCAP tests and benchmarks (numpy only, no simulator)."""

from __future__ import annotations

import numpy as np

from forcetune.logs import Event, Log, Signal

#: A start time on the Unix clock (2023-11-14), as a rig logger would stamp it, ns.
T0_NS = 1_700_000_000_000_000_000

CHANNELS = [("x_cmd", "m"), ("x_p", "m"), ("f", "N"), ("x_st", "m"), ("u", "V"), ("dp", "Pa")]


def synthetic_log(
    duration_s: float = 4.0,
    fs: float = 1024.0,
    *,
    t0_ns: int = T0_NS,
    seed: int = 0,
    channels: list[tuple[str, str]] = CHANNELS,
) -> Log:
    """A log shaped like a simulator run: a few sines plus noise per channel.

    Values differ per channel and per sample (noise), so any shuffled, shifted or lost
    sample shows up as a mismatch.
    """
    rng = np.random.default_rng(seed)
    n = round(duration_s * fs)
    t = np.arange(n) / fs
    scale = {"m": 1e-3, "N": 1e3, "V": 1.0, "Pa": 1e6}
    signals = {}
    for k, (name, unit) in enumerate(channels):
        v = scale[unit] * (
            np.sin(2 * np.pi * (1.5 + k) * t) + 0.3 * np.sin(2 * np.pi * 7.25 * t + k)
        )
        v = v + 1e-3 * scale[unit] * rng.standard_normal(n)
        signals[name] = Signal(name, v, fs, t0_ns, unit)
    return Log(
        signals,
        metadata={
            "mode": "position",
            "rig": "paper-case1",
            "excitation_id": "ms-test",
            "sample_rate_hz": repr(fs),
            "toolkit_version": "0.1.0",
            "start_time": "2023-11-14T22:13:20Z",
        },
        attachments={
            "rig.toml": b'[actuator]\nname = "test"\n',
            "excitation.json": b'{"format": "forcetune.excitation/1"}',
        },
        events=[
            Event(t0_ns + round(0.75e9), "stroke", "x_p near the end stop", "x_p", 0.049, 0.05),
            Event(t0_ns + round(1.5e9), "spool_saturation", "valve saturated", "u", 10.0, 10.0),
        ],
    )
