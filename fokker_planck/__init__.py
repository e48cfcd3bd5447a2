"""fokker_planck: noise and double-bracket dissipation on coadjoint orbits.

Spectral (SHTns) Fokker–Planck solver and structure-preserving Monte Carlo sampler for
stochastic Lie–Poisson systems on coadjoint orbits: the spheres of so(3) (rigid body,
magnets in physical units: :mod:`fokker_planck.magnets`), S² × S² of so(4) (the SO(4) rigid
body: :mod:`fokker_planck.systems.so4`), and the heavy top (sampler only).  The mathematics,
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
    "SphereBasis": "geometry.harmonics", "real_harmonics": "geometry.harmonics",
    "FokkerPlanckError": "errors", "InvalidParameterError": "errors", "InvalidTypeError": "errors", "SolverError": "errors", "CaseError": "errors",
    "EvolutionResult": "spectral.sphere.evolution", "evolve": "spectral.sphere.evolution",
    "GibbsDensity": "systems.laws", "exact_invariant_density": "systems.laws", "sphere_quadrature": "geometry.quadrature", "von_mises_fisher": "systems.laws",
    "Dissipation": "systems.model", "FunctionHamiltonian": "systems.model", "Hamiltonian": "systems.model", "HeavyTop": "systems.model", "Model": "systems.model", "Noise": "systems.model",
    "QuadraticHamiltonian": "systems.model", "rigid_body": "systems.model",
    "FokkerPlanckOperator": "spectral.sphere.operator", "coordinate_multipliers": "spectral.sphere.operator", "rotation_generators": "spectral.sphere.operator",
    "FokkerPlanckProblem": "spectral.sphere.problem",
    "Resolution": "geometry.resolution",
    "SDE_SCHEMES": "sampling.sde", "SampleResult": "sampling.sde", "TimeAverage": "sampling.sde", "VonMisesFisherInitial": "sampling.sde", "get_sde_scheme": "sampling.sde", "sample": "sampling.sde",
    "uniform_on_sphere": "sampling.sde", "von_mises_fisher_sample": "sampling.sde",
    "SpectrumResult": "spectral.sphere.spectrum", "relaxation_spectrum": "spectral.sphere.spectrum",
    "SteadyStateResult": "spectral.sphere.steady", "steady_state": "spectral.sphere.steady",
    "SCHEMES": "spectral.timestepping", "get_scheme": "spectral.timestepping",
    "SO4Hamiltonian": "systems.so4", "SO4Model": "systems.so4", "SO4Noise": "systems.so4", "so4_rigid_body": "systems.so4",
    "SO4Problem": "spectral.sphere_pair.problem", "ProductBasis": "geometry.product_harmonics", "SO4Operator": "spectral.sphere_pair.operator",
    "Orbit": "geometry.orbits", "Sphere": "geometry.orbits", "SpherePair": "geometry.orbits", "HeavyTopOrbit": "geometry.orbits",
    "SYSTEMS": "systems.registry", "system_kind": "systems.registry",
    "StateObservables": "sampling.observables",
    "lyapunov_exponents": "dynamics.lyapunov", "LyapunovResult": "dynamics.lyapunov", "combine_lyapunov_results": "dynamics.lyapunov",
    "exponent_sum_prediction": "dynamics.lyapunov", "compare_exponent_sum": "dynamics.lyapunov",
    "KickedRigidBody": "dynamics.kicked", "kicked_map": "dynamics.kicked", "kicked_lyapunov": "dynamics.kicked", "kicked_attractors": "dynamics.kicked",
    "common_noise_lie_trotter": "dynamics.kicked", "common_noise_heavy_top": "dynamics.kicked",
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
    try:  # a submodule: fokker_planck.spectral.sphere.problem etc.
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError:
        raise AttributeError(f"module 'fokker_planck' has no attribute {name!r}") from None


def __dir__():
    return __all__


if TYPE_CHECKING:  # for type checkers and IDEs: the eager imports
    from fokker_planck.geometry.harmonics import SphereBasis, real_harmonics  # noqa: F401
    from fokker_planck.errors import CaseError, FokkerPlanckError, InvalidParameterError, InvalidTypeError, SolverError  # noqa: F401
    from fokker_planck.spectral.sphere.evolution import EvolutionResult, evolve  # noqa: F401
    from fokker_planck.geometry.quadrature import sphere_quadrature  # noqa: F401
    from fokker_planck.systems.laws import GibbsDensity, exact_invariant_density, von_mises_fisher  # noqa: F401
    from fokker_planck.systems.model import Dissipation, FunctionHamiltonian, Hamiltonian, HeavyTop, Model, Noise, QuadraticHamiltonian, rigid_body  # noqa: F401
    from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator, coordinate_multipliers, rotation_generators  # noqa: F401
    from fokker_planck.spectral.sphere.problem import FokkerPlanckProblem  # noqa: F401
    from fokker_planck.geometry.resolution import Resolution  # noqa: F401
    from fokker_planck.sampling.sde import SDE_SCHEMES, SampleResult, TimeAverage, VonMisesFisherInitial, get_sde_scheme, sample, uniform_on_sphere, von_mises_fisher_sample  # noqa: F401
    from fokker_planck.spectral.sphere.spectrum import SpectrumResult, relaxation_spectrum  # noqa: F401
    from fokker_planck.spectral.sphere.steady import SteadyStateResult, steady_state  # noqa: F401
    from fokker_planck.spectral.timestepping import SCHEMES, get_scheme  # noqa: F401
    from fokker_planck.systems.so4 import SO4Hamiltonian, SO4Model, SO4Noise, so4_rigid_body  # noqa: F401
    from fokker_planck.spectral.sphere_pair.problem import SO4Problem  # noqa: F401
    from fokker_planck.geometry.product_harmonics import ProductBasis  # noqa: F401
    from fokker_planck.spectral.sphere_pair.operator import SO4Operator  # noqa: F401
    from fokker_planck.geometry.orbits import HeavyTopOrbit, Orbit, Sphere, SpherePair  # noqa: F401
    from fokker_planck.systems.registry import SYSTEMS, system_kind  # noqa: F401
    from fokker_planck.sampling.observables import StateObservables  # noqa: F401
    from fokker_planck.dynamics.kicked import KickedRigidBody, common_noise_heavy_top, common_noise_lie_trotter, kicked_attractors, kicked_lyapunov, kicked_map  # noqa: F401
    from fokker_planck.dynamics.lyapunov import LyapunovResult, combine_lyapunov_results, compare_exponent_sum, exponent_sum_prediction, lyapunov_exponents  # noqa: F401
    from fokker_planck.magnets import CubicAnisotropy, Magnet, MagnetModel, MagnetProblem, TensorAnisotropy, UniaxialAnisotropy  # noqa: F401
