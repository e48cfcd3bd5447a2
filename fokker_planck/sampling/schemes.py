"""The SDE schemes: a registry of split-step schemes with their weak orders (docs/maths.md §11)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from fokker_planck.errors import InvalidParameterError
from fokker_planck.systems.registry import system_kind

__all__ = ["SDEScheme", "get_sde_scheme"]


@dataclass(frozen=True)
class SDEScheme:
    """A split-step scheme.  ``max_relaxation_step`` is the largest dt·λ accepted, λ the
    relaxation rate of the dissipation (:class:`DriftRates`).

    Its drift step is explicit: near the energy minimum it multiplies a deviation by
    1 - λdt (Lie–Euler) or by 1 - λh + (λh)²/2 per half step h = dt/2 (midpoint), so it is
    stable for λdt < 2 (Lie–Trotter) and λdt < 4 (Strang); beyond it the mass is thrown
    off the minimum (θ = 1000, dt = 0.1: λdt = 67 puts it on the wrong axis).  The limits
    are set by accuracy, from the bias of the invariant mean energy above its minimum,
    ⟨h⟩ - h_min, against the exact Gibbs value (rigid body I = (1, 2, 3), c = 1, θ = 1000,
    β = 4 and 8000, 8192 particles, time averages; relative bias):

        λdt           0.05    0.1     0.2     0.5     1.0    2.0    3.0
        lie-trotter   +1.4%   +2.9%   +5.6%   +13%    +21%   +26%   +26%    (β = 4)
                      +1.8%   +3.4%   +6.9%   +20%    +57%   ×25    ×880    (β = 8000)
        strang        -0.04%  -0.1%   -0.2%   -1.6%   -5.9%  -19%   -34%    (β = 4)
                      -0.05%  -0.08%  -0.3%   -1.4%   -4.2%  +1.9%  +84%    (β = 8000)

    so the limits are where that bias reaches about 5 %: λdt ≤ 0.15 (Lie–Trotter) and
    λdt ≤ 1 (Strang).
    """

    name: str
    weak_order: int
    citation: str
    summary: str
    max_relaxation_step: float

    def kernel(self, system) -> Callable:
        """The compiled kernel of this scheme for ``system`` (from :data:`fokker_planck.systems.registry.SYSTEMS`;
        the first call imports the kernels' module, numba)."""
        return system_kind(system).kernel(self.name)


SDE_SCHEMES: dict[str, SDEScheme] = {
    s.name: s
    for s in (
        SDEScheme(
            name="lie-trotter",
            weak_order=1,
            citation="H. F. Trotter, Proc. AMS 10 (1959) 545; the paper's split step (appendix 'Numerical scheme')",
            summary="Lie-Euler drift rotation (Cayley), then the noise rotation exp(-(sum_i sigma_i dW_i)^)",
            max_relaxation_step=0.15,
        ),
        SDEScheme(
            name="strang",
            weak_order=2,
            citation="G. Strang, SIAM J. Numer. Anal. 5 (1968) 506; S. Ninomiya, N. Victoir, Appl. Math. Finance 15 (2008) 107; "
            "O. Rodrigues, J. Math. Pures Appl. 5 (1840) 380 (the exact single-axis rotations)",
            summary="half drift (Lie midpoint), exact single-axis noise rotations (Rodrigues) in random order, half drift; "
            "vectorised over blocks of particles, random numbers drawn per particle in step order",
            max_relaxation_step=1.0,
        ),
    )
}


def get_sde_scheme(name: str) -> SDEScheme:
    """The SDE scheme registered as ``name`` in :data:`SDE_SCHEMES`, or an InvalidParameterError listing the valid names."""
    try:
        return SDE_SCHEMES[name]
    except (KeyError, TypeError):
        raise InvalidParameterError(f"unknown SDE scheme {name!r}; valid schemes: {', '.join(sorted(SDE_SCHEMES))}") from None
