"""Work items for the tests of forcetune.parallel (a module the worker processes can import)."""

from __future__ import annotations

import os

import numpy as np

from forcetune.errors import InputError


def seeded(item: tuple[int, int]) -> list[float]:
    """A small seeded computation with BLAS in it: the same numbers wherever it runs."""
    seed, n = item
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    return (np.linalg.solve(a @ a.T + n * np.eye(n), rng.standard_normal(n))).tolist()


def picky(item: int) -> int:
    """Fails on some items, kills its worker on another."""
    if item == 3:
        raise InputError("item 3 is bad input\nsecond line")
    if item == 4:
        raise ZeroDivisionError("item 4 divides by zero")
    if item == 5:
        os._exit(9)  # the worker process dies
    return item * item
