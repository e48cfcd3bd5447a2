"""Magnetic nanoparticles in SI units: Brown's equation mapped onto the so(3) model (docs/maths.md §15).

``units``: the magnet, its anisotropy and its mapping onto a :class:`~fokker_planck.systems.model.Model`;
``problem``: :class:`MagnetProblem` (⟨m⟩, relaxation times, χ(ω), periodic states); ``curves``:
magnetisation curves; ``response``: the linear algebra behind τ_int, τ_ef and χ(ω); ``results``: the
frozen results.  This package is their one import surface.
"""

from fokker_planck.magnets.curves import MagnetisationCurveResult, gibbs_magnetisation, magnetisation_curve
from fokker_planck.magnets.problem import MagnetProblem
from fokker_planck.magnets.results import (MagnetisationResult, PeriodicStateResult, RelaxationResult,
                                           SusceptibilityResult)
from fokker_planck.magnets.units import (BOLTZMANN, ELECTRON_GYROMAGNETIC_RATIO, MU_0, CubicAnisotropy, Magnet,
                                         MagnetModel, TensorAnisotropy, UniaxialAnisotropy)

__all__ = ["ELECTRON_GYROMAGNETIC_RATIO", "BOLTZMANN", "MU_0", "UniaxialAnisotropy", "CubicAnisotropy",
           "TensorAnisotropy", "Magnet", "MagnetModel", "MagnetProblem", "MagnetisationResult",
           "MagnetisationCurveResult", "magnetisation_curve", "gibbs_magnetisation", "PeriodicStateResult",
           "RelaxationResult", "SusceptibilityResult"]
