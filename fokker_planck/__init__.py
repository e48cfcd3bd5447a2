"""fokker_planck: noise and double-bracket dissipation on coadjoint orbits.

Spectral (SHTns) Fokker–Planck solver and structure-preserving Monte Carlo sampler for
stochastic Lie–Poisson systems on the coadjoint spheres of so(3).  The mathematics,
signs and factors follow ``shared/MATH.md``; conventions are in
:mod:`fokker_planck.conventions`.

Typical use::

    import fokker_planck as fp
    model = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5),
                     dissipation=fp.Dissipation(theta=0.5))
    problem = fp.FokkerPlanckProblem(model, lmax=32)
    result = problem.steady_state()          # result.error_vs_exact ~ 1e-15
"""

from __future__ import annotations

from .basis import SphereBasis, real_harmonics
from .errors import FokkerPlanckError, InvalidParameterError, InvalidTypeError, SolverError
from .evolution import EvolutionResult, evolve
from .measures import GibbsDensity, exact_invariant_density, sphere_quadrature, von_mises_fisher
from .model import Dissipation, FunctionHamiltonian, Hamiltonian, HeavyTop, Model, Noise, QuadraticHamiltonian, rigid_body
from .operators import FokkerPlanckOperator, coordinate_multipliers, rotation_generators
from .problem import FokkerPlanckProblem
from .sde import SDE_SCHEMES, SampleResult, TimeAverage, VonMisesFisherInitial, get_sde_scheme, sample, uniform_on_sphere, von_mises_fisher_sample
from .spectrum import SpectrumResult, relaxation_spectrum
from .steady import SteadyStateResult, steady_state
from .timestepping import SCHEMES, get_scheme

__version__ = "0.1.0"

__all__ = [
    "Dissipation",
    "EvolutionResult",
    "FokkerPlanckError",
    "FokkerPlanckOperator",
    "FokkerPlanckProblem",
    "FunctionHamiltonian",
    "GibbsDensity",
    "Hamiltonian",
    "HeavyTop",
    "InvalidParameterError",
    "InvalidTypeError",
    "SolverError",
    "Model",
    "Noise",
    "QuadraticHamiltonian",
    "SCHEMES",
    "SDE_SCHEMES",
    "SampleResult",
    "TimeAverage",
    "VonMisesFisherInitial",
    "get_sde_scheme",
    "sample",
    "uniform_on_sphere",
    "von_mises_fisher_sample",
    "SpectrumResult",
    "SphereBasis",
    "SteadyStateResult",
    "coordinate_multipliers",
    "evolve",
    "exact_invariant_density",
    "get_scheme",
    "real_harmonics",
    "relaxation_spectrum",
    "rigid_body",
    "rotation_generators",
    "sphere_quadrature",
    "steady_state",
    "von_mises_fisher",
    "__version__",
]
