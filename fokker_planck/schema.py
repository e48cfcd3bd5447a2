"""Names and options, importable without numerics: reading a case file's schema or printing
``fokker-planck --help`` imports no numpy, scipy, shtns or numba.

The registries themselves (time-stepping and SDE schemes) live with their code; their names
are repeated here once, and a test checks that the two agree.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "SCHEMA",
    "schema_text",
    "DISSIPATION_FORMS",
    "HEAVY_TOP_CASIMIRS",
    "SO4_CASIMIRS",
    "INITIAL_KINDS",
    "TIME_SCHEME_NAMES",
    "SDE_SCHEME_NAMES",
    "DEFAULT_SDE_SCHEME",
    "SYSTEM_KINDS",
    "MAGNET_ANISOTROPIES",
    "VALIDATION_KINDS",
    "OBSERVABLE_NAMES",
    "OUTPUT_MARKER",
    "NUMBER", "POSITIVE", "NON_NEGATIVE", "POSITIVE_INT", "LMAX_VALUE", "BOOLEAN", "VECTOR3", "MATRIX3", "VECTORS3", "VECTOR", "MATRIX", "VECTORS", "TIMES",
]

#: forms of the double-bracket dissipation (:class:`fokker_planck.systems.model.Dissipation`)
DISSIPATION_FORMS = ("casimir", "noise-matched")
#: Casimirs of the heavy-top double bracket (:class:`fokker_planck.systems.model.HeavyTop`)
HEAVY_TOP_CASIMIRS = ("Pi.Gamma", "Gamma^2")
#: Casimirs of the so(4) double bracket (:class:`fokker_planck.systems.so4.SO4Model`): C2 = Π₁·Π₂, C1 = ½(|Π₁|² + |Π₂|²)
SO4_CASIMIRS = ("C2", "C1")
#: named initial densities (:meth:`fokker_planck.spectral.sphere.problem.FokkerPlanckProblem.initial`)
INITIAL_KINDS = ("uniform", "von-mises-fisher")
#: the keys of :data:`fokker_planck.spectral.timestepping.SCHEMES`
TIME_SCHEME_NAMES = ("bdf2", "cnab2", "crank-nicolson", "imex-euler", "implicit-euler", "sbdf2")
#: the keys of :data:`fokker_planck.sampling.sde.SDE_SCHEMES`
SDE_SCHEME_NAMES = ("lie-trotter", "strang")
#: the scheme of every entry point that samples (fp.sample, fp.lyapunov_exponents, case files, the CLI): weak order 2
DEFAULT_SDE_SCHEME = "strang"
SYSTEM_KINDS = ("rigid-body", "quadratic", "heavy-top", "so4-rigid-body", "magnet")
#: anisotropies of a magnet (:mod:`fokker_planck.magnets`)
MAGNET_ANISOTROPIES = ("uniaxial", "cubic", "tensor")
#: the keys of :data:`fokker_planck.validation.STRATEGIES`
VALIDATION_KINDS = ("invariant", "transient", "energy-law", "heavy-top", "exponent-sum", "magnet-ac", "magnet-transient")
#: the file that marks a directory as an output of this tool (:class:`fokker_planck.io.files.OutputDirectory`)
OUTPUT_MARKER = ".fokker-planck-output"
#: observables recorded by an evolution (:func:`fokker_planck.spectral.sphere.evolution.observables`), in CSV order
OBSERVABLE_NAMES = (
    "time", "mass", "min_density", "max_density", "mean_energy", "mean_Pi_1", "mean_Pi_2", "mean_Pi_3", "residual",
    "distance_to_steady_state", "error_vs_exact",
)

#: the kinds of value a case-file key takes (the "expected" of :data:`SCHEMA`)
NUMBER = "number"
POSITIVE = "positive number"
NON_NEGATIVE = "non-negative number"
POSITIVE_INT = "positive integer"
LMAX_VALUE = "positive integer or \"auto\""
BOOLEAN = "boolean"
VECTOR3 = "3-vector"
MATRIX3 = "3x3 matrix"
VECTORS3 = "list of 3-vectors"
VECTOR = "list of numbers"
MATRIX = "matrix (list of rows)"
VECTORS = "list of vectors"
TIMES = "list of positive times"

#: section -> key -> (expected, default, help)
SCHEMA: dict[str, dict[str, tuple[Any, Any, str]]] = {
    "system": {
        "kind": (SYSTEM_KINDS, "rigid-body", "rigid-body: h = ½Π·I⁻¹Π; quadratic: h = ½Π·AΠ + b·Π; heavy-top (sampler only); "
                 "so4-rigid-body: Π = JΩ + ΩJ on S² × S² (or a quadratic h on R⁶ from matrix and field); "
                 "magnet: a single-domain particle in SI units (Brown's equation; its model has c = σ = 1, θ = α, times in τ_N)"),
        "inertia": (VECTOR3, [1.0, 2.0, 3.0], "principal moments I (rigid-body, heavy-top)"),
        "moments": (VECTOR, [1.0, 2.0, 3.0, 4.0], "J = diag(λ₁, λ₂, λ₃, λ₄) of the SO(4) rigid body (so4-rigid-body)"),
        "matrix": (MATRIX, None, "symmetric A of a quadratic h: 3x3 (quadratic) or 6x6 in (Π₁, Π₂) (so4-rigid-body, instead of moments)"),
        "field": (VECTOR, None, "linear term b of a quadratic h: 3 (Zeeman field) or 6 numbers; magnet: the applied field B [T], 3 numbers; default zero"),
        "radius": (POSITIVE, 1.0, "radius c = |Π| of the coadjoint sphere S²_c (so(3); the Casimir is ½c²)"),
        "radii": (VECTOR, [1.0, 1.0], "radii [r₊, r₋] = [|Π₁ + Π₂|, |Π₁ - Π₂|] of the orbit S² × S² (so4-rigid-body)"),
        "chi": (VECTOR3, [0.0, 0.0, 1.0], "centre of mass χ (heavy-top)"),
        "mg": (NUMBER, 1.0, "weight mg (heavy-top)"),
        "casimir": (HEAVY_TOP_CASIMIRS + SO4_CASIMIRS, None, "Casimir of the double bracket: heavy-top Pi.Gamma (default) or Gamma^2; "
                    "so4-rigid-body C2 = Π₁·Π₂ (default) or C1 = ½(|Π₁|² + |Π₂|²)"),
        "anisotropy": (MAGNET_ANISOTROPIES, "uniaxial", "magnet: uniaxial -K1 (m·axis)²; cubic K1 Σα_i²α_j² + K2 α₁²α₂²α₃² (α_i = m·axes[i]); tensor m·𝒦m"),
        "k1": (NUMBER, None, "magnet: anisotropy constant K1 [J/m³] (uniaxial, cubic)"),
        "k2": (NUMBER, 0.0, "magnet: cubic anisotropy constant K2 [J/m³]"),
        "axis": (VECTOR3, [0.0, 0.0, 1.0], "magnet: the uniaxial axis"),
        "axes": (MATRIX3, None, "magnet: the cubic crystal axes, three orthonormal rows (default the identity)"),
        "tensor": (MATRIX3, None, "magnet: the symmetric anisotropy tensor 𝒦 [J/m³] (tensor)"),
        "volume": (POSITIVE, None, "magnet: particle volume V [m³]"),
        "saturation_magnetisation": (POSITIVE, None, "magnet: M_s [A/m]"),
        "temperature": (POSITIVE, None, "magnet: T [K]"),
        "damping": (POSITIVE, None, "magnet: Gilbert damping α"),
        "gyromagnetic_ratio": (POSITIVE, None, "magnet: γ [rad/(s T)] (default the electron's, 1.76085963023e11)"),
        "ac_amplitude": (POSITIVE, None, "magnet: amplitude B1 [T] of an AC field B(t) = field + B1 (ac_direction cos(ωt) + ac_sine_direction sin(ωt)) (with ac_angular_frequency)"),
        "ac_angular_frequency": (POSITIVE, None, "magnet: angular frequency ω [rad/s] of the AC field (not Hz: ω = 2π f)"),
        "ac_direction": (VECTOR3, None, "magnet: direction e of the AC field (default: the static field's, else the uniaxial axis, else z)"),
        "ac_sine_direction": (VECTOR3, None, "magnet: direction e′ of a second AC component in quadrature, B(t) = field + B1 (e cos ωt + e′ sin ωt): "
                              "e′ ⟂ e a field rotating from e towards e′ (default none: linearly polarised)"),
    },
    "noise": {
        "sigma": (POSITIVE, None, "isotropic noise σ_i = σ e_i, i = 1..3 (1..6 for so4-rigid-body; default 0.5 when no vectors are given)"),
        "vectors": (VECTORS, None, "noise vectors σ_i, one per row: 3-vectors (so(3), heavy-top) or 6-vectors in (Π₁, Π₂) (so4-rigid-body)"),
        "eta": (VECTORS3, None, "heavy-top Γ-noise vectors η_i (same count as σ_i)"),
    },
    "dissipation": {
        "theta": (NON_NEGATIVE, 0.0, "strength θ ≥ 0"),
        "form": (DISSIPATION_FORMS, "casimir", "casimir: θΠ×(Π×∇h); noise-matched: -θD∇h"),
    },
    "initial": {
        "kind": (INITIAL_KINDS, "uniform", "initial density"),
        "mean": (VECTOR3, [0.0, 0.0, 1.0], "von Mises–Fisher mean direction"),
        "kappa": (NON_NEGATIVE, 10.0, "von Mises–Fisher concentration κ"),
    },
    "solver": {
        "lmax": (LMAX_VALUE, 32, "spherical-harmonic truncation degree; \"auto\": the smallest that meets tol"),
        "tol": (POSITIVE, 1e-10, "tolerance of lmax = \"auto\" and of the resolution checks"),
        "method": (("exponential",) + TIME_SCHEME_NAMES, "exponential", "time integrator"),
        "dt": (POSITIVE, 0.05, "step of a stepping scheme"),
    },
    "time": {
        "t_end": (POSITIVE, 20.0, "final time (the cap when steady = true)"),
        "steady": (BOOLEAN, False, "evolve until ‖P - P∞‖/‖P∞‖ < steady_tol, P∞ the direct steady state (snapshots after that time are not written)"),
        "steady_tol": (POSITIVE, 1e-10, "steady-state criterion: relative L² distance to the direct steady state"),
        "snapshots": (TIMES, [], "times at which snapshots are written"),
        "outputs": (POSITIVE_INT, 100, "number of observable records over [0, t_end]"),
    },
    "monte-carlo": {
        "particles": (POSITIVE_INT, 100000, "number of sample paths"),
        "dt": (POSITIVE, 0.05, "time step"),
        "seed": (POSITIVE_INT, 1, "seed of the random streams"),
        "scheme": (SDE_SCHEME_NAMES, DEFAULT_SDE_SCHEME, "SDE scheme"),
        "t_end": (POSITIVE, None, "final time (default: [time] t_end)"),
        "burn_in": (NON_NEGATIVE, None, "start of time averages (default: half of t_end)"),
        "block": (POSITIVE_INT, 16, "streams of 4096 particles per batch"),
        "workers": (POSITIVE_INT, None, "worker processes (default: every usable core for a run of seconds or more)"),
    },
    "validation": {
        "kind": (VALIDATION_KINDS, "invariant", "what is validated"),
        "degree": (POSITIVE_INT, 4, "highest degree L of the ⟨Y_lm⟩ moments"),
        "bins": (POSITIVE_INT, 24, "number of equal-area bins"),
        "times": (TIMES, [0.25, 1.0, 4.0], "comparison times of a transient"),
        "record_every": (POSITIVE_INT, 10, "steps between time-average records"),
        "probe": (VECTOR3, None, "magnet-ac, magnet-transient: the direction e of the observable m·e (default: the AC direction, else the field's, else the axis)"),
        "start": (VECTOR3, None, "magnet-transient: every path starts at m = start (normalised)"),
        "periods": (POSITIVE_INT, 4, "magnet-ac: periods recorded after the burn-in ([monte-carlo] burn_in, rounded up to whole periods)"),
        "records_per_period": (POSITIVE_INT, 32, "magnet-ac: records of m·e per period (dt is cut to divide them)"),
        "harmonics": (POSITIVE_INT, 2, "magnet-ac: harmonics of <m·e> compared (with the mean)"),
        "quick": ("table", {}, "overrides of [monte-carlo]/[solver]/[time] for the quick mode"),
        "full": ("table", {}, "overrides for the full mode"),
    },
}


def schema_text() -> str:
    """The case-file keys as text, one per line under its [section]: key, expected value, default and help (the epilogue of ``fokker-planck --help``)."""
    lines = []
    for sec, keys in SCHEMA.items():
        lines.append(f"[{sec}]")
        for key, (exp, default, help_) in keys.items():
            exp_s = " | ".join(f'"{e}"' for e in exp) if isinstance(exp, tuple) else exp
            lines.append(f"  {key:<11} {exp_s}; default {default!r}: {help_}")
    return "\n".join(lines)


