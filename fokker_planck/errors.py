"""Exception classes of the package, and the exit statuses of the command line.

Every user error is an :class:`InvalidParameterError` or :class:`InvalidTypeError`; each
message names the bad value and what was expected.  They subclass the built-in
``ValueError``/``TypeError`` so that callers who do not know this package can still
catch them.  A numerical failure (a blown-up time stepper, a singular factorisation,
NaN, an invariant law that is not unique) is a :class:`SolverError`: the input was
admissible, the computation could not give a trustworthy answer.
"""

from __future__ import annotations

__all__ = [
    "FokkerPlanckError",
    "InvalidParameterError",
    "InvalidTypeError",
    "SolverError",
    "CaseError",
    "EXIT_OK",
    "EXIT_VALIDATION_FAILED",
    "EXIT_BAD_INPUT",
    "EXIT_NOT_TRUSTED",
    "EXIT_INTERRUPTED",
]


class FokkerPlanckError(Exception):
    """Base class of every error raised on purpose by ``fokker_planck``."""


class InvalidParameterError(FokkerPlanckError, ValueError):
    """A parameter has a value outside its admissible set."""


class InvalidTypeError(FokkerPlanckError, TypeError):
    """A parameter has the wrong type or shape."""


class CaseError(InvalidParameterError):
    """A case file (or an option overriding it) has a bad key or value."""


class SolverError(FokkerPlanckError, ArithmeticError):
    """A numerical failure: blow-up, NaN, a singular factorisation, a non-unique solution."""


#: the computation finished and every result is converged / every validation check passed
EXIT_OK = 0
#: a validation report has a failing check
EXIT_VALIDATION_FAILED = 1
#: bad input: a file, key, value or option (nothing was computed or written)
EXIT_BAD_INPUT = 2
#: a numerical failure, or a result that is not converged to its stated tolerance
EXIT_NOT_TRUSTED = 3
#: interrupted (SIGINT); what was finished is kept
EXIT_INTERRUPTED = 130
