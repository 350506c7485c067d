"""Exceptions that carry a user-facing message.

The command line turns :class:`InputError` into a one-line message and exit status 2,
and :class:`Refused` into a one-line message and exit status 1.  Library callers can
catch them like any other exception.
"""


class ForcetuneError(Exception):
    """Base class of the errors forcetune raises on purpose."""

    exit_code = 2


class InputError(ForcetuneError, ValueError):
    """Bad input: a file, an option or a combination of them that cannot be used.

    The message names the problem (file, key, value, limit) in one line.
    """

    exit_code = 2


class Refused(ForcetuneError):
    """A valid request whose result would be unsafe (an unstable or over-stroke design).

    Raised where the caller can override the decision with ``force=True``.
    """

    exit_code = 1
