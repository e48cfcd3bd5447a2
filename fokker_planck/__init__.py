"""fokker_planck: noise and double-bracket dissipation on coadjoint orbits.

Spectral (SHTns) Fokker–Planck solver and structure-preserving Monte Carlo sampler for
stochastic Lie–Poisson systems on coadjoint orbits: the spheres of so(3) (rigid body,
magnets in physical units: :mod:`fokker_planck.magnets`), S² × S² of so(4) (the SO(4) rigid
body: :mod:`fokker_planck.so4`), and the heavy top (sampler only).  The mathematics,
signs and factors follow ``docs/maths.md``; conventions are in
:mod:`fokker_planck.conventions`.

Importing the package imports no numerics: each name below is loaded from its module on
first use (``fp.Model`` imports numpy, ``fp.FokkerPlanckProblem`` scipy and SHTns,
``fp.sample`` numba), so ``import fokker_planck`` and the command line's ``--help`` are fast.

Typical use::

    import fokker_planck as fp
    model = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5),
                     dissipation=fp.Dissipation(theta=0.5))
    problem = fp.FokkerPlanckProblem(model, lmax=32)
    result = problem.steady_state()          # result.error_vs_exact ~ 1e-15
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

#: public name -> the module that defines it
_LAZY = {
    "SphereBasis": "basis", "real_harmonics": "basis",
    "FokkerPlanckError": "errors", "InvalidParameterError": "errors", "InvalidTypeError": "errors", "SolverError": "errors", "CaseError": "errors",
    "EvolutionResult": "evolution", "evolve": "evolution",
    "GibbsDensity": "measures", "exact_invariant_density": "measures", "sphere_quadrature": "measures", "von_mises_fisher": "measures",
    "Dissipation": "model", "FunctionHamiltonian": "model", "Hamiltonian": "model", "HeavyTop": "model", "Model": "model", "Noise": "model",
    "QuadraticHamiltonian": "model", "rigid_body": "model",
    "FokkerPlanckOperator": "operators", "coordinate_multipliers": "operators", "rotation_generators": "operators",
    "FokkerPlanckProblem": "problem",
    "Resolution": "resolution",
    "SDE_SCHEMES": "sde", "SampleResult": "sde", "TimeAverage": "sde", "VonMisesFisherInitial": "sde", "get_sde_scheme": "sde", "sample": "sde",
    "uniform_on_sphere": "sde", "von_mises_fisher_sample": "sde",
    "SpectrumResult": "spectrum", "relaxation_spectrum": "spectrum",
    "SteadyStateResult": "steady", "steady_state": "steady",
    "SCHEMES": "timestepping", "get_scheme": "timestepping",
    "SO4Hamiltonian": "so4", "SO4Model": "so4", "SO4Noise": "so4", "so4_rigid_body": "so4",
    "SO4Problem": "so4_problem", "ProductBasis": "product_basis", "SO4Operator": "so4_operator",
    "Orbit": "orbits", "Sphere": "orbits", "SpherePair": "orbits", "HeavyTopOrbit": "orbits",
    "SYSTEMS": "systems", "system_kind": "systems",
    "StateObservables": "observables",
    "lyapunov_exponents": "lyapunov", "LyapunovResult": "lyapunov", "combine_lyapunov_results": "lyapunov",
    "exponent_sum_prediction": "lyapunov", "compare_exponent_sum": "lyapunov",
    "KickedRigidBody": "kicked", "kicked_map": "kicked", "kicked_lyapunov": "kicked", "kicked_attractors": "kicked",
    "common_noise_lie_trotter": "kicked", "common_noise_heavy_top": "kicked",
    "Magnet": "magnets", "MagnetModel": "magnets", "MagnetProblem": "magnets", "UniaxialAnisotropy": "magnets",
    "CubicAnisotropy": "magnets", "TensorAnisotropy": "magnets",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
        globals()[name] = value  # later look-ups skip this function
        return value
    try:  # a submodule: fokker_planck.problem etc.
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError:
        raise AttributeError(f"module 'fokker_planck' has no attribute {name!r}") from None


def __dir__():
    return __all__


if TYPE_CHECKING:  # for type checkers and IDEs: the eager imports
    from .basis import SphereBasis, real_harmonics  # noqa: F401
    from .errors import CaseError, FokkerPlanckError, InvalidParameterError, InvalidTypeError, SolverError  # noqa: F401
    from .evolution import EvolutionResult, evolve  # noqa: F401
    from .measures import GibbsDensity, exact_invariant_density, sphere_quadrature, von_mises_fisher  # noqa: F401
    from .model import Dissipation, FunctionHamiltonian, Hamiltonian, HeavyTop, Model, Noise, QuadraticHamiltonian, rigid_body  # noqa: F401
    from .operators import FokkerPlanckOperator, coordinate_multipliers, rotation_generators  # noqa: F401
    from .problem import FokkerPlanckProblem  # noqa: F401
    from .resolution import Resolution  # noqa: F401
    from .sde import SDE_SCHEMES, SampleResult, TimeAverage, VonMisesFisherInitial, get_sde_scheme, sample, uniform_on_sphere, von_mises_fisher_sample  # noqa: F401
    from .spectrum import SpectrumResult, relaxation_spectrum  # noqa: F401
    from .steady import SteadyStateResult, steady_state  # noqa: F401
    from .timestepping import SCHEMES, get_scheme  # noqa: F401
    from .so4 import SO4Hamiltonian, SO4Model, SO4Noise, so4_rigid_body  # noqa: F401
    from .so4_problem import SO4Problem  # noqa: F401
    from .product_basis import ProductBasis  # noqa: F401
    from .so4_operator import SO4Operator  # noqa: F401
    from .orbits import HeavyTopOrbit, Orbit, Sphere, SpherePair  # noqa: F401
    from .systems import SYSTEMS, system_kind  # noqa: F401
    from .observables import StateObservables  # noqa: F401
    from .kicked import KickedRigidBody, common_noise_heavy_top, common_noise_lie_trotter, kicked_attractors, kicked_lyapunov, kicked_map  # noqa: F401
    from .lyapunov import LyapunovResult, combine_lyapunov_results, compare_exponent_sum, exponent_sum_prediction, lyapunov_exponents  # noqa: F401
    from .magnets import CubicAnisotropy, Magnet, MagnetModel, MagnetProblem, TensorAnisotropy, UniaxialAnisotropy  # noqa: F401
