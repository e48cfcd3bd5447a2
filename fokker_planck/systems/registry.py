"""The one registry of system kinds: the only place that tells systems apart by their class.

Every other module asks :func:`system_kind` (or the system's ``orbit``) what it needs: the
sampler's kernels and their arguments, the drift's rates that bound the step, whether the
spectral solver applies.  Entries name their functions as ``"module:attribute"`` inside the
package, resolved on first use, so reading the registry imports no numerics.

=============  =======================  =====================  ============================
name           model                    case-file kinds        orbit
=============  =======================  =====================  ============================
``so3``        model.Model              rigid-body, quadratic, Sphere (S²_c)
                                        magnet
``heavy-top``  model.HeavyTop           heavy-top              HeavyTopOrbit (sampler only)
``so4``        so4.SO4Model             so4-rigid-body         SpherePair (S² × S²)
=============  =======================  =====================  ============================
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

from fokker_planck.errors import InvalidTypeError

__all__ = ["SystemKind", "SYSTEMS", "system_kind", "resolve"]


def resolve(ref: str):
    """The object a registry entry names as ``"module:attribute"`` (a module of this package)."""
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(f"fokker_planck.{module}"), attr)


@dataclass(frozen=True)
class SystemKind:
    """One kind of system.

    ``kernels``: SDE scheme name -> its compiled kernel; ``kernel_args``: system -> the
    kernel's coefficient arrays; ``drift_rates``: (system, scales) -> :class:`~fokker_planck.sampling.rates.DriftRates`;
    ``state_scaled_rates``: the rates grow with the states (checked again during a run);
    ``spectral``: the Fokker–Planck solver applies; ``problem``: its problem class (what
    :class:`~fokker_planck.spectral.sphere.problem.FokkerPlanckProblem` builds); ``case_kinds``: its [system] kinds;
    ``tangent_kernels``: SDE scheme name -> the kernel of that scheme with its tangent map
    (:mod:`fokker_planck.dynamics.lyapunov`), empty where the exponents are not implemented;
    ``drift_divergence``: the divergence of the drift on the orbit (the exponent sum's integrand).
    """

    name: str
    model: str
    case_kinds: tuple[str, ...]
    kernels: dict[str, str] = field(default_factory=dict)
    kernel_args: str = ""
    drift_rates: str = ""
    state_scaled_rates: bool = False
    spectral: bool = True
    problem: str = ""
    tangent_kernels: dict[str, str] = field(default_factory=dict)
    drift_divergence: str = ""

    @property
    def model_class(self) -> type:
        return resolve(self.model)

    def kernel(self, scheme: str):
        """The compiled kernel of ``scheme`` for this system (imports numba on first use)."""
        return resolve(self.kernels[scheme])

    def sampler_arguments(self, system) -> tuple:
        return resolve(self.kernel_args)(system)

    def rates(self, system, **scales):
        return resolve(self.drift_rates)(system, **scales)

    @property
    def problem_class(self) -> type:
        """The Fokker–Planck problem class of this system (InvalidParameterError when it has none)."""
        if not self.problem:
            from fokker_planck.errors import InvalidParameterError

            raise InvalidParameterError(f"the {self.name} system has no spectral Fokker–Planck solver (its orbit is not compact): sample it instead")
        return resolve(self.problem)


SYSTEMS: dict[str, SystemKind] = {
    k.name: k
    for k in (
        SystemKind(
            name="so3", model="systems.model:Model", case_kinds=("rigid-body", "quadratic", "magnet"),
            kernels={"lie-trotter": "sampling.kernels.rotations:so3_lie_trotter", "strang": "sampling.kernels.rotations:so3_strang"},
            kernel_args="sampling.sde:so3_kernel_args", drift_rates="sampling.rates:so3_drift_rates", problem="spectral.sphere.problem:FokkerPlanckProblem",
            tangent_kernels={"lie-trotter": "dynamics.tangent_kernels:so3_lie_trotter_tangent", "strang": "dynamics.tangent_kernels:so3_strang_tangent"},
            drift_divergence="dynamics.lyapunov:so3_drift_divergence",
        ),
        SystemKind(
            name="heavy-top", model="systems.model:HeavyTop", case_kinds=("heavy-top",),
            kernels={"lie-trotter": "sampling.kernels.rotations:heavy_top_lie_trotter", "strang": "sampling.kernels.rotations:heavy_top_strang"},
            kernel_args="sampling.sde:heavy_top_kernel_args", drift_rates="sampling.rates:heavy_top_drift_rates",
            state_scaled_rates=True, spectral=False,
            tangent_kernels={"lie-trotter": "dynamics.tangent_kernels:heavy_top_lie_trotter_tangent", "strang": "dynamics.tangent_kernels:heavy_top_strang_tangent"},
            drift_divergence="dynamics.lyapunov:heavy_top_drift_divergence",
        ),
        SystemKind(
            name="so4", model="systems.so4:SO4Model", case_kinds=("so4-rigid-body",),
            kernels={"lie-trotter": "sampling.kernels.so4:so4_lie_trotter", "strang": "sampling.kernels.so4:so4_strang"},
            kernel_args="sampling.kernels.so4:so4_kernel_args", drift_rates="sampling.rates:so4_drift_rates", problem="spectral.sphere_pair.problem:SO4Problem",
        ),
    )
}


def system_kind(system) -> SystemKind:
    """The registry entry of ``system`` (InvalidTypeError for an object that is none of them)."""
    for kind in SYSTEMS.values():
        if isinstance(system, kind.model_class):
            return kind
    names = ", ".join(k.model.split(":")[1] for k in SYSTEMS.values())
    raise InvalidTypeError(f"system must be one of {names}, got {system!r}")

