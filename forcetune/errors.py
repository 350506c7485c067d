"""Exceptions and warnings that carry a user-facing message.

The command line turns :class:`InputError` into a one-line message and exit status 2,
and :class:`Refused` into a one-line message and exit status 1.  Library callers can
catch them like any other exception.

The warnings of a stage (``model.warnings``, ``tuned.warnings``, ``result.warnings``) are
lists of one-line messages that the command line prints and the files record; the
notebook API (:mod:`forcetune.api`) also issues each through :mod:`warnings`, in one of
the :class:`ForcetuneWarning` categories below, so that a notebook shows them and a
script can filter them (``warnings.simplefilter("error", DataQualityWarning)``).
"""

from typing import Any


class ForcetuneError(Exception):
    """Base class of the errors forcetune raises on purpose.

    Attributes
    ----------
    exit_code : int
        Exit status of the command line (2 bad input, 1 a stated refusal).
    details : dict
        Extra JSON-ready fields for scripts: with ``--json`` the command line merges them
        into its one error object ``{"error": ..., "exit_status": ..., **details}``
        (:func:`forcetune.cli.common.print_error`); empty unless a subclass says more.
    """

    exit_code = 2

    def __init__(self, *args: Any, details: dict[str, Any] | None = None):
        super().__init__(*args)
        self._details = dict(details or {})

    @property
    def details(self) -> dict[str, Any]:
        """Extra fields of the ``--json`` error object (those given when raised, e.g. a
        limit refusal's :meth:`~forcetune.rig.limits.LimitRefusal.details`; none by
        default)."""
        return dict(getattr(self, "_details", {}))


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


class ForcetuneWarning(UserWarning):
    """Base category of the warnings forcetune's notebook API issues."""


class DataQualityWarning(ForcetuneWarning):
    """The data a result rests on is weaker than it should be: fewer measured periods
    than excited, low coherence, a start-up transient, a fit that does not explain the
    measurement, nonlinear distortion, logs that disagree."""


class RobustnessWarning(ForcetuneWarning):
    """The design or the verification holds with less margin than asked: drawn rigs out
    of spec or unstable, drift the design does not survive, a spec written despite a
    failed check, a filter that needs double precision."""


class LimitsWarning(ForcetuneWarning):
    """A rig limit is reached or would be: stroke, velocity, force, valve, limit events
    in the log."""
