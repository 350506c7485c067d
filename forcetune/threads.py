"""How many threads the numerical libraries (BLAS, OpenMP) may use while forcetune works.

forcetune's linear algebra is small and repeated: state-space matrices of a few dozen
states, least-squares fits over a few hundred excited lines, the crest-factor search's
elementwise work on a few thousand samples.  A multi-threaded BLAS spends more on waking
and synchronising its threads than it saves on such calls, and on a shared machine its
threads fight every other process for the cores: the reference-grid excitation design
took 44 s with the default thread count against 7 s with one thread, in the same minute,
on this project's 2-core machine under load.  So the command line runs with **one**
thread per library unless told otherwise (``forcetune --threads N`` or the environment
variable ``FORCETUNE_THREADS``).  No result may depend on the count; the tests run the
excitation design, identification and tuning at 1 and 2 threads and compare.

:func:`thread_limit` is the one place the limit is set.  It limits the libraries already
loaded (with ``threadpoolctl``) and, for those loaded later -- the command line imports
numpy and scipy only when a command needs them -- sets the environment variables they
read when they load; both are restored when the context ends.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from forcetune.errors import InputError

#: Environment variable giving the thread count when ``--threads`` is not given.
ENV = "FORCETUNE_THREADS"
#: Thread count when neither ``--threads`` nor :data:`ENV` says otherwise.
DEFAULT_THREADS = 1
#: Environment variables through which the numerical libraries take their thread count.
LIBRARY_ENV = (
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def thread_count(value: int | str | None = None) -> int:
    """The thread count to use: ``value``, else :data:`ENV`, else :data:`DEFAULT_THREADS`.

    Parameters
    ----------
    value : int or str, optional
        A count given by the user (``--threads``).

    Returns
    -------
    int
        A count of 1 or more.

    Raises
    ------
    InputError
        If the count (given or from :data:`ENV`) is not a whole number of at least 1.
    """
    source = "--threads"
    if value is None:
        value = os.environ.get(ENV)
        source = ENV
        if value is None or not value.strip():
            return DEFAULT_THREADS
    text = str(value).strip()
    if not text.isascii() or not text.isdigit() or int(text) < 1:
        raise InputError(f"{source} = {value!r}: the thread count must be a whole number >= 1")
    return int(text)


@contextmanager
def thread_limit(count: int) -> Iterator[int]:
    """Limit BLAS and OpenMP to ``count`` threads inside the context.

    Parameters
    ----------
    count : int
        Threads each library may use (1 or more).

    Yields
    ------
    int
        ``count``.
    """
    saved = {name: os.environ.get(name) for name in LIBRARY_ENV}
    os.environ.update({name: str(count) for name in LIBRARY_ENV})
    try:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=count):
            yield count
    finally:
        for name, old in saved.items():
            if old is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = old


def current_limit() -> int:
    """The thread count in force: that of the enclosing :func:`thread_limit` (which the
    command line enters with ``--threads``), read from the variables it sets; else
    :func:`thread_count`.  Work handed to other processes (:mod:`forcetune.parallel`)
    runs with it, so a result does not depend on where it ran."""
    text = os.environ.get(LIBRARY_ENV[0], "").strip()
    if text.isascii() and text.isdigit() and int(text) >= 1:
        return int(text)
    return thread_count()
