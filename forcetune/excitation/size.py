"""How large an excitation may be: its samples are counted from the arguments, before
anything is allocated.

A file of ``(transient_periods + periods) * period_samples + fade_out_samples + 1``
samples is held as float64 by the design (one period, oversampled 16x for the
inter-sample peak), the writers (the whole file) and the simulator (a dozen channels of
the file's length).  ``--periods 1000000000`` would ask for 59.6 TiB and ``--period 1e7``
for hundreds of GiB: such requests are refused with the figure, in one line, instead of
failing with a MemoryError after minutes.

The caps are generous for a test lab: :data:`MAX_FILE_SAMPLES` is 4.6 h at 1024 Hz
(68 min at 4096 Hz), 128 MiB per float64 channel; :data:`MAX_PERIOD_SAMPLES` is a
period of 256 s at 1024 Hz (a line spacing of 3.9 mHz), whose 16x oversampled
reconstruction (the inter-sample peak) takes 32 MiB.  These bound memory, not time:
the crest-factor search grows faster than the period (a 64 s period at 1024 Hz, 1248
lines, ran for more than 8 min with 4 starts on this 2-core machine at load 3.6), so a
long period is better designed with ``--phases schroeder``.
"""

from __future__ import annotations

from forcetune.errors import InputError

#: Most samples in one excitation file (fades and all).
MAX_FILE_SAMPLES = 2**24

#: Most samples in one period.
MAX_PERIOD_SAMPLES = 2**18

#: Bytes of one sample of one channel (float64).
BYTES_PER_SAMPLE = 8

#: Oversampling of the reconstruction of one period on which inter-sample values are
#: evaluated (the inter-sample peak).
OVERSAMPLE = 16


def binary_size(n_bytes: float) -> str:
    """``n_bytes`` in binary units for messages (``59.6 TiB``, ``512 MiB``)."""
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    value, unit = float(n_bytes), units[0]
    for unit in units:
        if value < 1024 or unit == units[-1]:
            break
        value /= 1024
    return f"{value:.3g} {unit}" if unit != "B" else f"{int(value)} B"


def file_samples(
    period_samples: int, periods: int, transient_periods: int, fade_out_samples: int
) -> int:
    """Samples in an excitation file (see :attr:`~forcetune.excitation.Multisine.n_samples`)."""
    return (int(transient_periods) + int(periods)) * int(period_samples) + int(fade_out_samples) + 1


def check_size(
    sample_rate_hz: float,
    period_samples: int,
    periods: int,
    transient_periods: int,
    fade_out_samples: int,
) -> None:
    """Refuse an excitation larger than the caps, naming what it would need.

    Parameters
    ----------
    sample_rate_hz : float
        Sample rate, Hz (for the message).
    period_samples : int
        Samples per period.
    periods, transient_periods : int
        Measured and transient periods.
    fade_out_samples : int
        Samples of the fade-out appended after the measured periods.

    Raises
    ------
    InputError
        A period over :data:`MAX_PERIOD_SAMPLES` or a file over :data:`MAX_FILE_SAMPLES`,
        with the memory one float64 channel of it would need.
    """
    fs = float(sample_rate_hz)
    if period_samples > MAX_PERIOD_SAMPLES:
        raise InputError(
            f"a period of {period_samples / fs:g} s is {period_samples} samples at {fs:g} Hz:"
            f" its {OVERSAMPLE}x oversampled reconstruction (the inter-sample peak) would need"
            f" {binary_size(period_samples * OVERSAMPLE * BYTES_PER_SAMPLE)} and the file"
            f" {binary_size(_file_bytes(period_samples, periods, transient_periods, fade_out_samples))};"
            f" the longest period is {MAX_PERIOD_SAMPLES} samples"
            f" ({MAX_PERIOD_SAMPLES / fs:g} s at {fs:g} Hz)"
        )
    n = file_samples(period_samples, max(periods, 0), max(transient_periods, 0), fade_out_samples)
    if n > MAX_FILE_SAMPLES:
        raise InputError(
            f"{transient_periods} transient + {periods} measured periods of {period_samples}"
            f" samples are {n:.4g} samples ({n / fs / 3600:.4g} h at {fs:g} Hz), which would"
            f" need {binary_size(n * BYTES_PER_SAMPLE)} per float64 channel; an excitation"
            f" file holds at most {MAX_FILE_SAMPLES} samples"
            f" ({MAX_FILE_SAMPLES / fs / 3600:.3g} h at {fs:g} Hz): use fewer or shorter periods"
        )


def _file_bytes(period_samples: int, periods: int, transient_periods: int, fade: int) -> int:
    n = file_samples(period_samples, max(periods, 0), max(transient_periods, 0), fade)
    return n * BYTES_PER_SAMPLE
