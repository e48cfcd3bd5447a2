"""Exception classes of the package.

Every user error is one of these; each message names the bad value and what was
expected. They subclass the built-in ``ValueError``/``TypeError`` so that callers who
do not know this package can still catch them.
"""

from __future__ import annotations

__all__ = ["FokkerPlanckError", "InvalidParameterError", "InvalidTypeError"]


class FokkerPlanckError(Exception):
    """Base class of every error raised on purpose by ``fokker_planck``."""


class InvalidParameterError(FokkerPlanckError, ValueError):
    """A parameter has a value outside its admissible set."""


class InvalidTypeError(FokkerPlanckError, TypeError):
    """A parameter has the wrong type or shape."""
