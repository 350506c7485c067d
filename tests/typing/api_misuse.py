"""Three misuses of the notebook API that ``mypy --strict`` must catch (tests/test_api_types.py).

Each line with a "misuse" comment is wrong on purpose; the test asserts that mypy reports an
error on exactly those lines and on no other.  Never run.
"""

from __future__ import annotations

import numpy as np

import forcetune as ft


def misuses() -> None:
    exc = ft.design_excitation(band_hz=(0.5, 20.0), peak=0.002)
    log = ft.log_from_arrays(1024.0, x_cmd=np.zeros(8), x_p=np.zeros(8))
    model = ft.identify(log, excitation=exc)
    print(model.no_such_attribute)  # misuse: a wrong attribute
    tuned = ft.tune(model, rig=3)  # misuse: a rig given as a number
    f_n: float = tuned.coefficients  # misuse: a TuneResult's coefficients used as a number
    print(f_n)
