"""One strategy per kind of validation ([validation] kind): what to run (solver, sampler) and
which checks of :mod:`.checks` to apply.  :data:`STRATEGIES` is the registry, keyed by the
names of :data:`fokker_planck.schema.VALIDATION_KINDS`; a new kind is one new entry.

=============  =========  =================================================================
kind           systems    runs, and checks
=============  =========  =================================================================
invariant      so3        steady state: solver vs exact (deterministic), time-averaged
                          sampler moments and bins vs solver and vs exact, KS of the
                          energy of the final states
energy-law     so3        as invariant, and the energy of the final states against the
                          exact uniform-measure law of h (rigid body, θ = 0)
transient      so3        from a von Mises–Fisher bump: at each time, iid samples vs the
                          evolved density
heavy-top      heavy-top  sampler only: Casimirs, the Γ-marginal (uniform at θ = 0; the
                          paper's Gibbs claim with dissipation), the linear bound on |Π|
                          (paper §6.3)
invariant      so4        steady state on S² × S²: solver vs exact (when known), time-averaged
                          products B_k(n₊)B_k'(n₋) of the sampler vs solver and vs exact (Wald
                          χ²), the orbit kept, the law of n₊·n₋ (figure)
transient      so4        from the uniform law: at each time, iid samples' products of
                          harmonics vs the SDIRK3-evolved density
exponent-sum   so3        Σλ of the tangent dynamics vs the exact sum from the solver's E∞h
magnet-ac      so3        a magnet under B₀ + B₁(e cos ωt + e′ sin ωt) ([system] ac_*; e′ for
               (magnet)   a rotating field): the sampler's per-path Fourier coefficients of m·e
                          (and m·e′) over whole periods after the burn-in vs the harmonic-balance
                          periodic state (mean, in-phase and out-of-phase parts; the loss per
                          cycle); burn-in vs relaxation time
magnet-        so3        a magnet from the point start m = [validation] start: ⟨m·e⟩ at
transient      (magnet)   [validation] times, iid paths vs the backward equation
=============  =========  =================================================================

"systems" are names of :data:`fokker_planck.systems.registry.SYSTEMS`.  :func:`strategy_for` picks a
case's strategy: its kind's, if that applies to the case's system; else the system's only
strategy if it has one (the heavy top: its case files may leave [validation] kind at the
default); else an InvalidParameterError naming the [system] kinds the kind needs.  A magnet case
with an AC field ([system] ac_*) is refused by every kind but magnet-ac (they would validate B₀ alone).

A strategy's ``run(case, out, tag)`` returns an :class:`Outcome`; figures go to ``out``
(none if None) as ``{tag}-*.png``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Callable

import numpy as np

from fokker_planck.io.cases import Case
from fokker_planck.errors import InvalidParameterError
from fokker_planck.systems.model import HeavyTop, Model
from fokker_planck.spectral.sphere.problem import FokkerPlanckProblem
from fokker_planck.sampling.sde import TimeAverage, VonMisesFisherInitial
from fokker_planck.sampling.sde import sample as _sample
from fokker_planck.validation.statistics import BinGrid, Check, ks_energy, moment_features
from fokker_planck.systems.registry import SYSTEMS
from fokker_planck.sampling.observables import ProductHarmonicFeatures
from fokker_planck.validation.checks import (
    magnet_harmonics_check, magnet_transient_check, z_check, BURN_IN_RELAXATION_TIMES,
    orbit_check, product_moment_check, so4_solver_vs_exact_check, so4_steady_state_check,
    _energy_law_checks, _uniform_limit_claim, burn_in_check, casimirs_check, compare_samples, compare_time_averages, evolution_check,
    gamma_marginal_claims, momentum_bound_check, solver_vs_exact_check, stationarity_check, steady_state_check,
)
from fokker_planck.validation.figures import case_figures, momentum_figure, so4_figures
from fokker_planck.validation.references import Reference, backward_means, exact_reference, heavy_top_gamma_laws


def sample(*args, **kw):
    """:func:`fokker_planck.sampling.sde.sample`, whole: a check is never made on an interrupted run's part."""
    return _sample(*args, **kw).whole()

__all__ = ["Outcome", "Strategy", "STRATEGIES", "strategy_for"]


@dataclass(frozen=True)
class Outcome:
    """What a strategy made of a case: ``checks`` (not yet Holm-controlled), ``info`` (sample
    sizes, seeds, solver settings: JSON-ready), ``figures`` (name -> file name in ``out``),
    ``timings`` (seconds of the solver and the sampler, as ``solver_s``, ``sampler_s``)."""

    checks: list[Check]
    info: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Strategy:
    """One [validation] kind: ``runs`` maps each system it applies to (names of
    :data:`~fokker_planck.systems.registry.SYSTEMS`) to its ``run(case, out, tag) -> Outcome``."""

    name: str
    runs: dict[str, Callable[[Case, Path | None, str], Outcome]]

    @property
    def systems(self) -> tuple[str, ...]:
        return tuple(self.runs)

    def run(self, case: Case, out: Path | None, tag: str) -> Outcome:
        need = minimum_particles(case["validation"]["degree"], case["validation"]["bins"])
        if case["monte-carlo"]["particles"] < need:
            raise case.blame(InvalidParameterError(
                f"particles = {case['monte-carlo']['particles']} is too few for the validation's statistics: expected at least {need} "
                f"(10 per degree of freedom of its largest chi-square test, 5 expected per bin)"), ("monte-carlo", "particles"))
        return self.runs[case.kind.name](case, out, tag)


def minimum_particles(degree: int, bins: int) -> int:
    """The fewest particles whose statistics mean what they say: a Wald χ² of p means with the covariance
    estimated from n particles is Hotelling's T², (n-1)p/(n-p) F(p, n-p), which the χ²_p reference
    approximates to a factor 1 + p/n (n ≥ 10p: within 10 %, and the covariance has full rank); a binned
    Pearson χ² needs about 5 expected counts per bin."""
    p = max((degree + 1) ** 2 - 1, bins - 1)
    return max(10 * p, 5 * bins)


# -- picklable features (worker processes receive the accumulators' factories) --------------
class _Moments:
    """States (n, d) -> :func:`~fokker_planck.validation.statistics.moment_features` of degree ``degree`` of the
    columns ``columns`` (a 3-vector per state): a plain object, so it pickles (no closure)."""

    def __init__(self, degree: int, columns: slice = slice(None)) -> None:
        self.degree, self.columns = int(degree), columns

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return moment_features(self.degree)(X[:, self.columns])


class _Columns:
    """States (n, d) -> the columns ``columns`` (picklable)."""

    def __init__(self, columns: slice) -> None:
        self.columns = columns

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return X[:, self.columns]


# -- so(3): the spectral solver against the sampler ----------------------------------------
def _steady_state(case: Case, out: Path | None, tag: str, *, energy_law: bool) -> Outcome:
    """The invariant law: solver steady state (and its convergence in lmax when the exact law
    is known), time averages of the sampler after the burn-in, the energy of the final states."""
    v, mc = case["validation"], case["monte-carlo"]
    seed = mc["seed"]
    timings: dict[str, float] = {}
    checks: list[Check] = []
    figures: dict = {}
    info: dict = {}
    model: Model = case.system
    degree, bins = v["degree"], BinGrid(v["bins"])
    problem = FokkerPlanckProblem(model, lmax=case["solver"]["lmax"])
    ts = time.perf_counter()
    st = problem.steady_state()
    timings["solver_s"] = time.perf_counter() - ts
    x = st.coefficients
    ref = Reference(name="solver", x=x, lmax=problem.lmax, radius=model.radius, hamiltonian=model.hamiltonian, degree=degree, bins=bins)
    ref_exact = exact_reference(model, degree=degree, bins=bins)
    convergence = []
    if problem.exact is not None:
        convergence = [(L, FokkerPlanckProblem(model, lmax=L).steady_state().error_vs_exact) for L in (4, 8, 12, 16, 24) if L < problem.lmax]
        convergence.append((problem.lmax, st.error_vs_exact))
        checks.append(solver_vs_exact_check(st, lmax=problem.lmax))
    checks.append(steady_state_check(st))
    checks.append(burn_in_check(case.burn_in, problem.spectrum(k=2)))
    accs = [partial(TimeAverage, _Moments(degree), t_start=case.burn_in, name="moments"), partial(TimeAverage, bins.one_hot, t_start=case.burn_in, name="bins")]
    ts = time.perf_counter()
    r = sample(model, particles=mc["particles"], dt=mc["dt"], t_end=case.mc_t_end, seed=seed, scheme=mc["scheme"], accumulators=accs,
               record_every=v["record_every"], block=mc["block"], workers=mc["workers"])
    timings["sampler_s"] = time.perf_counter() - ts
    mom, occ = r.accumulators
    for reference in [ref] + ([ref_exact] if ref_exact is not None else []):
        checks += compare_time_averages(mom, occ, reference, degree=degree, label="sampler")
    energies = model.hamiltonian.value(r.final)
    checks.append(ks_energy("sampler final states: law of h vs solver (KS)", energies, ref.energy, seed=seed))
    if energy_law:
        checks += _energy_law_checks(model, energies, seed)
    info.update(particles=r.particles_done, steps=r.steps, dt=r.dt, t_end=r.t_end, burn_in=case.burn_in, scheme=r.scheme, seed=seed,
                effective_sample_size=float(np.min(mom.effective_sample_size)), lmax=problem.lmax, exact_law=None if problem.exact is None else problem.exact.describe())
    if out is not None:
        figures = case_figures(out, tag, problem=problem, x=x, law=ref.energy, points=r.final, ref_exact=ref_exact, energies=energies, moment_checks=checks, convergence=convergence)
    return Outcome(checks=checks, info=info, figures=figures, timings=timings)


def _invariant(case: Case, out: Path | None, tag: str) -> Outcome:
    return _steady_state(case, out, tag, energy_law=False)


def _energy_law(case: Case, out: Path | None, tag: str) -> Outcome:
    return _steady_state(case, out, tag, energy_law=True)


def _transient(case: Case, out: Path | None, tag: str) -> Outcome:
    """From a von Mises–Fisher bump: the solver's evolution against iid samples at each output time."""
    v, mc = case["validation"], case["monte-carlo"]
    seed = mc["seed"]
    timings: dict[str, float] = {}
    checks: list[Check] = []
    figures: dict = {}
    info: dict = {}
    model: Model = case.system
    degree, bins = v["degree"], BinGrid(v["bins"])
    problem = FokkerPlanckProblem(model, lmax=case["solver"]["lmax"])
    init = case["initial"]
    if init["kind"] != "von-mises-fisher":
        raise InvalidParameterError(f"{case.source}: a transient validation needs [initial] kind = \"von-mises-fisher\"")
    times = v["times"]
    x0 = problem.initial("von-mises-fisher", mean=init["mean"], kappa=init["kappa"])
    ts = time.perf_counter()
    ev = problem.evolve(x0, t_end=times[-1], output_times=times)
    timings["solver_s"] = time.perf_counter() - ts
    checks.append(evolution_check(ev))
    ts = time.perf_counter()
    r = sample(model, particles=mc["particles"], dt=mc["dt"], t_end=times[-1], seed=seed, scheme=mc["scheme"], snapshot_times=times,
               initial=VonMisesFisherInitial(mean=init["mean"], kappa=init["kappa"], radius=model.radius), block=mc["block"], workers=mc["workers"])
    timings["sampler_s"] = time.perf_counter() - ts
    for t, xt in zip(ev.times[1:], ev.snapshots[1:]):
        pts = r.snapshots[min(r.snapshots, key=lambda s: abs(s - t))]
        ref = Reference(name=f"solver at t = {t:g}", x=xt, lmax=problem.lmax, radius=model.radius, hamiltonian=model.hamiltonian, degree=degree, bins=bins)
        checks += compare_samples(pts, ref, hamiltonian=model.hamiltonian, degree=degree, bins=bins, label=f"t = {t:g}", seed=seed)
    last_t = ev.times[-1]
    info.update(particles=r.particles_done, dt=r.dt, scheme=r.scheme, seed=seed, times=list(times), lmax=problem.lmax, initial=init)
    if out is not None:
        figures = case_figures(out, tag, problem=problem, x=ev.coefficients, law=ref.energy, points=r.snapshots[max(r.snapshots)], ref_exact=None,
                               energies=model.hamiltonian.value(r.snapshots[max(r.snapshots)]), moment_checks=checks[-3:], convergence=None)
        info["figure_time"] = last_t
    return Outcome(checks=checks, info=info, figures=figures, timings=timings)


# -- the heavy top: sampler only -------------------------------------------------------------
def _heavy_top(case: Case, out: Path | None, tag: str) -> Outcome:
    """Casimirs; at θ = 0 the uniform limit of the Γ-marginal and the §6.3 bound, else the
    stationarity of h and the two Γ-marginal claims."""
    ht: HeavyTop = case.system
    mc, v = case["monte-carlo"], case["validation"]
    degree = v["degree"]
    t_end = case.mc_t_end
    times = sorted({t for t in v["times"] if t < t_end} | {case.burn_in, t_end})
    accs = [partial(TimeAverage, _Moments(degree, columns=slice(3, 6)), t_start=case.burn_in, name="gamma-moments"),
            partial(TimeAverage, _Columns(slice(3, 6)), t_start=case.burn_in, name="gamma-mean")]
    r = sample(ht, particles=mc["particles"], dt=mc["dt"], t_end=t_end, seed=mc["seed"], scheme=mc["scheme"], snapshot_times=times, accumulators=accs,
               record_every=v["record_every"], block=mc["block"], workers=mc["workers"])
    X = r.final
    checks = [casimirs_check(ht, X)]
    mom, gmean = r.accumulators
    mean_gamma = np.round(gmean.mean, 4).tolist()
    info: dict = {}
    figures: dict = {}
    if ht.theta == 0:
        claim, trend = _uniform_limit_claim(r.snapshots, t_start=case.burn_in)
        checks.append(claim)
        info["gamma3_trend"] = trend
        info["time_averaged_gamma"] = {"from": case.burn_in, "mean": mean_gamma}
        if np.all(ht.eta == 0):
            checks.append(momentum_bound_check(ht, r.snapshots))
    else:
        # stationarity of the sampled law between the end of the burn-in and t_end, so that
        # the claim below is tested against an invariant law and not a transient
        h0, h1 = ht.energy(r.snapshots[min(r.snapshots, key=lambda t: abs(t - case.burn_in))]), ht.energy(X)
        checks.append(stationarity_check(h0, h1, t0=case.burn_in, t1=t_end))
        checks += gamma_marginal_claims(mom, heavy_top_gamma_laws(ht), degree=degree, burn_in=case.burn_in, mean_gamma=mean_gamma)
    info.update({"particles": r.particles_done, "dt": r.dt, "t_end": r.t_end, "scheme": r.scheme, "seed": mc["seed"], "burn_in": case.burn_in,
                 "mean_abs_Pi_at": {f"{t:g}": float(np.mean(np.linalg.norm(Xt[:, :3], axis=1))) for t, Xt in r.snapshots.items()}})
    if out is not None:
        figures.update(momentum_figure(out, tag, name=case.name, ht=ht, snapshots=r.snapshots))
    return Outcome(checks=checks, info=info, figures=figures)


# -- S² × S²: the SO(4) rigid body ----------------------------------------------------------------
#: the degree per sphere of the relaxation time behind the burn-in check (its slowest mode is smooth)
BURN_IN_LMAX = 10


def _so4_features(case: Case):
    return ProductHarmonicFeatures(degree=case["validation"]["degree"], radii=case.system.radii)


def _so4_invariant(case: Case, out: Path | None, tag: str) -> Outcome:
    """The invariant law on S² × S²: the solver's steady state against the exact law (when known) and the
    sampler's time averages of B_k(n₊)B_k'(n₋) after the burn-in against both."""
    from fokker_planck.spectral.sphere_pair.operator import gibbs_coefficients

    v, mc = case["validation"], case["monte-carlo"]
    seed, model = mc["seed"], case.system
    timings: dict[str, float] = {}
    problem = FokkerPlanckProblem(model, lmax=case["solver"]["lmax"], tol=case["solver"]["tol"])
    ts = time.perf_counter()
    st = problem.steady_state()
    timings["solver_s"] = time.perf_counter() - ts
    checks: list[Check] = [so4_steady_state_check(st)]
    if st.error_vs_exact is not None:
        checks.append(so4_solver_vs_exact_check(st))
    # the burn-in needs 1/|Re λ₁| to a few digits: the slowest mode at a moderate degree, to 1e-6
    spec = (problem if problem.lmax <= BURN_IN_LMAX else FokkerPlanckProblem(model, lmax=BURN_IN_LMAX)).spectrum(k=1, tol=1e-6)
    checks.append(burn_in_check(case.burn_in, spec))
    feats = _so4_features(case)
    ts = time.perf_counter()
    r = sample(model, particles=mc["particles"], dt=mc["dt"], t_end=case.mc_t_end, seed=seed, scheme=mc["scheme"],
               accumulators=[partial(TimeAverage, feats, t_start=case.burn_in, name="product-moments")],
               record_every=v["record_every"], block=mc["block"], workers=mc["workers"])
    timings["sampler_s"] = time.perf_counter() - ts
    mom = r.accumulators[0]
    checks.append(orbit_check(model, r.final))
    X = problem.basis.matrix_form(st.coefficients)
    checks.append(product_moment_check("sampler time averages vs solver: products of harmonics (Wald χ²)", mom.mean, mom.cov,
                                       feats.expectations(X), degree=feats.degree))
    if model.gibbs_beta is not None:
        Xe = problem.basis.matrix_form(gibbs_coefficients(model, problem.lmax))
        checks.append(product_moment_check("sampler time averages vs exact law: products of harmonics (Wald χ²)", mom.mean, mom.cov,
                                           feats.expectations(Xe), degree=feats.degree))
    info = {"particles": r.particles_done, "steps": r.steps, "dt": r.dt, "t_end": r.t_end, "burn_in": case.burn_in, "scheme": r.scheme, "seed": seed,
            "effective_sample_size": float(np.min(mom.effective_sample_size)), "lmax": problem.lmax, "features": feats.size,
            "exact_law": None if model.gibbs_beta is None else {"law": "uniform" if model.gibbs_beta == 0 else "gibbs", "beta": model.gibbs_beta},
            "mean_n_plus_dot_n_minus_solver": problem.observables(st.coefficients)["mean_n_plus_dot_n_minus"]}
    figures = so4_figures(out, tag, problem=problem, x=st.coefficients, points=r.final, name=case.name) if out is not None else {}
    return Outcome(checks=checks, info=info, figures=figures, timings=timings)


def _so4_transient(case: Case, out: Path | None, tag: str) -> Outcome:
    """From the uniform law: the SDIRK3 evolution against iid samples at each of [validation] times."""
    v, mc = case["validation"], case["monte-carlo"]
    seed, model = mc["seed"], case.system
    times = v["times"]
    problem = FokkerPlanckProblem(model, lmax=case["solver"]["lmax"], tol=case["solver"]["tol"])
    feats = _so4_features(case)
    timings: dict[str, float] = {}
    checks: list[Check] = []
    ts = time.perf_counter()
    x, t, states = problem.initial(), 0.0, {}
    ok, time_error = True, 0.0
    for t_next in times:
        seg = problem.evolve(x, t_end=t_next - t, dt=case["solver"]["dt"])
        x, t, ok = seg.coefficients[-1], t_next, ok and seg.counters["gmres_converged"]
        time_error += seg.counters["time_error"]
        states[t_next] = x
    timings["solver_s"] = time.perf_counter() - ts
    checks.append(Check(name="solver evolution converged (Krylov stages; time error by step doubling <= tol)", kind="deterministic",
                        statistic=time_error, dof=None, p_value=None, tolerance=problem.tol, passed=bool(ok and time_error <= problem.tol),
                        detail=seg.message))
    ts = time.perf_counter()
    r = sample(model, particles=mc["particles"], dt=mc["dt"], t_end=times[-1], seed=seed, scheme=mc["scheme"], snapshot_times=times,
               block=mc["block"], workers=mc["workers"])
    timings["sampler_s"] = time.perf_counter() - ts
    for t_k, xt in states.items():
        pts = r.snapshots[min(r.snapshots, key=lambda s: abs(s - t_k))]
        f = feats(pts)
        cov = np.cov(f, rowvar=False) / f.shape[0]
        checks.append(product_moment_check(f"t = {t_k:g}: iid samples vs solver, products of harmonics (Wald χ²)", f.mean(axis=0), cov,
                                           feats.expectations(problem.basis.matrix_form(xt)), degree=feats.degree))
    checks.append(orbit_check(model, r.final))
    info = {"particles": r.particles_done, "dt": r.dt, "scheme": r.scheme, "seed": seed, "times": list(times), "lmax": problem.lmax,
            "solver_dt": case["solver"]["dt"]}
    figures = so4_figures(out, tag, problem=problem, x=x, points=r.final, name=f"{case.name}, t = {times[-1]:g}") if out is not None else {}
    return Outcome(checks=checks, info=info, figures=figures, timings=timings)


# -- the sum of the Lyapunov exponents: sampler (tangent dynamics) vs solver (E∞h) --------------------
def _exponent_sum(case: Case, out: Path | None, tag: str) -> Outcome:
    """Σλ of the scheme from the tangent dynamics (CLT over particles) against the exact sum of the SDE
    from the spectral steady state (docs/maths.md §13): a two-sided z-test, Holm-controlled with the
    report's other statistical checks.  The scheme's dt bias is not in the error bar: the case's dt
    must make it small (Strang: O(dt²)); the check's detail states dt and the scheme."""
    from fokker_planck.dynamics.lyapunov import compare_exponent_sum, exponent_sum_prediction, lyapunov_exponents

    mc, model = case["monte-carlo"], case.system
    timings: dict[str, float] = {}
    ts = time.perf_counter()
    pred = exponent_sum_prediction(model, lmax=case["solver"]["lmax"], tol=case["solver"]["tol"])
    timings["solver_s"] = time.perf_counter() - ts
    checks: list[Check] = [Check(name="solver: exponent-sum prediction converged (E∞h at two degrees)", kind="deterministic",
                                 statistic=pred.error, dof=None, p_value=None, tolerance=case["solver"]["tol"], passed=bool(pred.converged),
                                 detail=pred.message)]
    ts = time.perf_counter()
    r = lyapunov_exponents(model, particles=mc["particles"], dt=mc["dt"], t_end=case.mc_t_end, burn_in=case.burn_in, seed=mc["seed"], scheme=mc["scheme"])
    timings["sampler_s"] = time.perf_counter() - ts
    cmp = compare_exponent_sum(r, pred)
    checks.append(Check(name="sampler exponent sum vs solver prediction (two-sided z-test)", kind="statistical", statistic=cmp.z, dof=None,
                        p_value=cmp.p_value, detail=cmp.message, extra={"sampled": cmp.sampled, "standard_error": cmp.standard_error, "predicted": cmp.predicted}))
    info = {"particles": r.particles, "dt": r.dt, "t_end": r.t_end, "burn_in": r.burn_in, "scheme": r.scheme, "seed": r.seed,
            "exponents": list(map(float, r.exponents)), "standard_errors": list(map(float, r.standard_errors)), "sum": r.sum,
            "sum_standard_error": r.sum_standard_error, "predicted_sum": pred.value, "mean_energy": pred.mean_energy, "lmax": pred.lmax}
    return Outcome(checks=checks, info=info, figures={}, timings=timings)


# -- magnets: the sampler under the same B(t) as the solver ----------------------------------------
class _PointStart:
    """All paths at Π₀ (picklable initial law of :func:`~fokker_planck.sampling.sde.sample`)."""

    def __init__(self, point) -> None:
        self.point = np.asarray(point, dtype=float)

    def __call__(self, rng, n: int) -> np.ndarray:
        return np.tile(self.point, (n, 1))


class _Projections:
    """States (n, 3) -> (Π·e_j)/c (n, F), the observables m·e_j for the rows e_j of ``E`` (F, 3) (picklable)."""

    def __init__(self, E, radius: float) -> None:
        self.E, self.radius = np.asarray(E, dtype=float), float(radius)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return (X @ self.E.T) / self.radius


def _magnet_of(case: Case):
    magnet = case.magnet
    if magnet is None:
        raise InvalidParameterError(f"{case.source}: [validation] kind = {case['validation']['kind']!r} needs [system] kind = \"magnet\"")
    return magnet


def _probe(case: Case, mp, default=None) -> np.ndarray:
    """e of the observable m·e: [validation] probe, else ``default``, else MagnetProblem's default direction."""
    v = case["validation"]["probe"]
    return mp._direction(v if v is not None else default)


def _magnet_with_field(magnet, field):
    from fokker_planck.magnets import Magnet

    return Magnet(anisotropy=magnet.anisotropy, volume=magnet.volume, saturation_magnetisation=magnet.saturation_magnetisation,
                  temperature=magnet.temperature, damping=magnet.damping, field=field, gyromagnetic_ratio=magnet.gyromagnetic_ratio)


def _magnet_ac(case: Case, out: Path | None, tag: str) -> Outcome:
    """The periodic state under B(t) = B₀ + B₁(e cos ωt + e′ sin ωt): the harmonic-balance solution against the sampler.

    The sampler runs the same B(t) (:class:`~fokker_planck.sampling.sde.PeriodicDrive`) for a burn-in of whole periods
    (≥ [monte-carlo] burn_in) and then [validation] periods more, recording the probes m·e_j [validation]
    records_per_period times per period; each path's Fourier coefficients over that window
    (:class:`~fokker_planck.sampling.sde.HarmonicAverage`) are independent across paths, so their mean has the CLT covariance.
    The probes: e (the AC direction), e′ for a rotating or elliptic field ([system] ac_sine_direction), and
    [validation] probe when it is another direction.  The loss per cycle -μ∮⟨m⟩·dB = -2πμB₁[Im(e·m₁) + Re(e′·m₁)] is
    a linear function of the first two probes' features.  dt is the largest step ≤ [monte-carlo] dt that divides
    the record spacing (whole steps per period).  The scheme's dt bias is not in the error bar: the case's dt must
    make it small against it (Strang, weak order 2: at magnet-ac.toml's particle Im e·m₁ is off by about 1e-3 at
    dt = 0.038 τ_N and by 1e-4 at 0.01; validation/bench_magnet_sampler.py measures the order)."""
    from fokker_planck.io.magnet_cases import ac_directions
    from fokker_planck.magnets import MagnetProblem
    from fokker_planck.sampling.sde import HarmonicAverage, PeriodicDrive

    magnet = _magnet_of(case)
    ac = case.ac_field
    if ac is None:
        raise InvalidParameterError(f"{case.source}: [validation] kind = \"magnet-ac\" needs [system] ac_amplitude and ac_angular_frequency (the AC field)")
    v, mc, sol = case["validation"], case["monte-carlo"], case["solver"]
    seed = mc["seed"]
    timings: dict[str, float] = {}
    mp = MagnetProblem(magnet, lmax=sol["lmax"], tol=sol["tol"])
    e_ac, e_sin = ac_directions(case)
    probes = [e_ac] + ([e_sin] if e_sin is not None else [])
    names = ["m·e"] + (["m·e′"] if e_sin is not None else [])
    if v["probe"] is not None:
        p = _probe(case, mp)
        if all(abs(float(p @ q)) < 1 - 1e-12 for q in probes):
            probes.append(p)
            names.append("m·probe")
    E = np.array(probes)  # (F, 3)
    F = E.shape[0]
    K = v["harmonics"]
    ts = time.perf_counter()
    ps = mp.periodic_state(amplitude=ac["amplitude"], frequency=ac["angular_frequency"], direction=e_ac, sine_direction=e_sin)
    timings["solver_s"] = time.perf_counter() - ts
    checks: list[Check] = [Check(name="solver periodic state converged (harmonic balance: tail, residual, rounding, resolution)", kind="deterministic",
                                 statistic=max(ps.harmonic_tail, ps.residual, ps.rounding), dof=None, p_value=None, tolerance=ps.tolerance,
                                 passed=bool(ps.converged), detail=ps.message)]
    if ps.harmonic_count < K:
        raise InvalidParameterError(f"{case.source}: [validation] harmonics = {K} is more than the {ps.harmonic_count} the periodic state carries")
    expected = ps.harmonics[: K + 1] @ E.T  # (K + 1, F): e_j·m_k
    # the burn-in against the slowest relaxation of the static problems at the extremes of the field and at B₀
    # (a rotating field: B₀ ± B₁e and B₀ ± B₁e′)
    taus = []
    extremes = [(0.0, e_ac), (-1.0, e_ac), (1.0, e_ac)] + ([(-1.0, e_sin), (1.0, e_sin)] if e_sin is not None else [])
    for sgn, u in extremes:
        mk = _magnet_with_field(magnet, np.asarray(magnet.field) + sgn * ac["amplitude"] * u)
        spec = FokkerPlanckProblem(mk.model().model, lmax=mp.lmax).spectrum(k=1)
        taus.append((spec.relaxation_time, spec.converged, sgn))
    tau = max(t for t, _, _ in taus)
    drive = PeriodicDrive.from_magnet(mp.mapping, amplitude=ac["amplitude"], frequency=ac["angular_frequency"], direction=e_ac, direction2=e_sin)
    P = drive.period
    n_rec = v["records_per_period"]
    every = max(1, math.ceil(P / n_rec / mc["dt"]))
    dt = P / (n_rec * every)
    burn_periods = max(1, math.ceil(case.burn_in / P - 1e-9))
    burn = burn_periods * P
    periods = v["periods"]
    t_end = (burn_periods + periods) * P
    fields = "B₀ and B₀ ± B₁e" + (", B₀ ± B₁e′" if e_sin is not None else "")
    checks.append(Check(name=f"burn-in covers >= 8 relaxation times (static fields {fields}; initial bias <= e^-8)", kind="deterministic",
                        statistic=burn / tau, dof=None, p_value=None, tolerance=BURN_IN_RELAXATION_TIMES,
                        passed=bool(all(c for _, c, _ in taus) and burn >= BURN_IN_RELAXATION_TIMES * tau),
                        detail=f"burn-in {burn_periods} period(s) = {burn:.4g} τ_N; relaxation times 1/|Re λ₁| " +
                               ", ".join(f"{t:.4g}" + ("" if c else " (NOT converged)") for t, c, _ in taus) + f" τ_N at {fields}"))
    acc = partial(HarmonicAverage, _Projections(E, case.system.radius), frequency=drive.frequency, harmonics=K, t_start=burn, name="harmonics")
    ts = time.perf_counter()
    r = sample(case.system, particles=mc["particles"], dt=dt, t_end=t_end, seed=seed, scheme=mc["scheme"], accumulators=[acc],
               record_every=every, block=mc["block"], workers=mc["workers"], keep_final=False, drive=drive)
    timings["sampler_s"] = time.perf_counter() - ts
    h = r.accumulators[0]
    sampled = h.harmonics()  # (K + 1, F)
    detail = (f"{h.particles} paths, {periods} period(s) of {P:.4g} τ_N after a burn-in of {burn:.4g} τ_N, {n_rec} records per period, "
              f"dt = {dt:.4g} τ_N ({r.scheme}); effective sample size >= {float(np.min(h.effective_sample_size)):.0f}; "
              + "; ".join(f"{nm}: first harmonic sampled {sampled[1, j].real:.5f}{sampled[1, j].imag:+.5f}i, solver "
                          f"{expected[1, j].real:.5f}{expected[1, j].imag:+.5f}i" for j, nm in enumerate(names)))
    checks.append(magnet_harmonics_check(h.mean, h.cov, expected, detail=detail, probes=", ".join(names)))
    # the loop area: loss per cycle = -2πμB₁[Im(e·m₁) + Re(e′·m₁)]; features: -2 Im f₁ at 2F + j, 2 Re f₁ at F + j
    mu, B1 = magnet.moment, ac["amplitude"]
    g = np.zeros(h.mean.size)
    g[2 * F] = np.pi * mu * B1
    if e_sin is not None:
        g[F + 1] = -np.pi * mu * B1
    loss, loss_se = float(g @ h.mean), float(math.sqrt(max(float(g @ h.cov @ g), 0.0)))
    checks.append(z_check("sampler vs solver: dynamic hysteresis loss per cycle -μ∮<m>·dB [J] (z-test)", loss, loss_se, float(ps.loss_per_cycle),
                          detail="loss per cycle = -2πμB₁[Im(e·m₁) + Re(e′·m₁)]" + ("" if e_sin is not None else " (e′ = 0)")
                                 + f", μB₁/kT = {mu * B1 / magnet.thermal_energy:.4g}"))
    info = {"particles": r.particles_done, "steps": r.steps, "dt": dt, "t_end": t_end, "burn_in": burn, "scheme": r.scheme, "seed": seed,
            "records_per_period": n_rec, "periods": periods, "harmonics": K, "lmax": mp.lmax,
            "effective_sample_size": float(np.min(h.effective_sample_size)), "drive": drive.describe(), "period_tau_N": P,
            "period_s": P * mp.mapping.time_unit, "probe": e_ac.tolist(), "probes": E.tolist(), "probe_names": names, "ac_direction": e_ac.tolist(),
            "ac_sine_direction": None if e_sin is None else e_sin.tolist(),
            "sampled_harmonics": [[float(z.real), float(z.imag)] for z in sampled[:, 0]],
            "solver_harmonics": [[float(z.real), float(z.imag)] for z in expected[:, 0]],
            "sampled_harmonics_by_probe": [[[float(z.real), float(z.imag)] for z in col] for col in sampled.T],
            "solver_harmonics_by_probe": [[[float(z.real), float(z.imag)] for z in col] for col in expected.T],
            "features_mean": h.mean.tolist(), "features_cov": h.cov.tolist(),
            "loss_per_cycle_J": {"solver": ps.loss_per_cycle, "sampled": loss, "standard_error": loss_se},
            "relaxation_times_tau_N": [t for t, _, _ in taus], "solver_harmonic_count": ps.harmonic_count}
    return Outcome(checks=checks, info=info, figures={}, timings=timings)


def _magnet_transient(case: Case, out: Path | None, tag: str) -> Outcome:
    """From the point start m = [validation] start (every path): ⟨m·e⟩ at [validation] times, the sampler's iid
    paths (the same paths at every time: the covariance across times) against the backward equation
    (:func:`~.references.backward_means`), at lmax and lmax + 8 (their agreement the solver's check)."""
    from fokker_planck.magnets import MagnetProblem
    from fokker_planck.magnets.response import _unit_coefficients

    magnet = _magnet_of(case)
    v, mc, sol = case["validation"], case["monte-carlo"], case["solver"]
    seed = mc["seed"]
    if v["start"] is None:
        raise InvalidParameterError(f"{case.source}: [validation] kind = \"magnet-transient\" needs [validation] start (the direction of m at t = 0)")
    m0 = np.asarray(v["start"], dtype=float)
    if not np.linalg.norm(m0) > 0:
        raise InvalidParameterError(f"{case.source}: [validation] start = {v['start']}: expected a non-zero 3-vector")
    m0 = m0 / np.linalg.norm(m0)
    model = case.system
    c = model.radius
    mp = MagnetProblem(magnet, lmax=sol["lmax"], tol=sol["tol"])
    e = _probe(case, mp)
    times = list(v["times"])
    timings: dict[str, float] = {}
    ts = time.perf_counter()
    vals, tails = {}, {}
    for L in (mp.lmax, mp.lmax + 8):
        op = mp.problem.operator if L == mp.lmax else FokkerPlanckProblem(model, lmax=L).operator
        vals[L], tails[L] = backward_means(op.matrix, _unit_coefficients(L, e), c * m0, [0.0] + times, lmax=L)
    timings["solver_s"] = time.perf_counter() - ts
    ref, fine = vals[mp.lmax], vals[mp.lmax + 8]
    diff = float(np.max(np.abs(ref - fine)))
    start_err = abs(ref[0] - float(e @ m0))
    tol = sol["tol"]
    checks: list[Check] = [Check(name="solver: <m·e>(t) from the point start by the backward equation, converged in lmax (lmax vs lmax + 8) and exact at t = 0",
                                 kind="deterministic", statistic=max(diff, start_err), dof=None, p_value=None, tolerance=math.sqrt(tol),
                                 passed=bool(diff <= math.sqrt(tol) and start_err <= 1e-12),
                                 detail=f"lmax {mp.lmax}: max difference to lmax {mp.lmax + 8} {diff:.2g}, largest spectral tail of the backward function "
                                        f"{float(np.max(tails[mp.lmax])):.2g}; A(Π₀) reproduced to {start_err:.1g}")]
    ts = time.perf_counter()
    r = sample(model, particles=mc["particles"], dt=mc["dt"], t_end=times[-1], seed=seed, scheme=mc["scheme"], snapshot_times=times,
               initial=_PointStart(c * m0), block=mc["block"], workers=mc["workers"], keep_final=False)
    timings["sampler_s"] = time.perf_counter() - ts
    keys = [min(r.snapshots, key=lambda s_: abs(s_ - t)) for t in times]
    values = np.stack([(r.snapshots[k] @ e) / c for k in keys], axis=1)
    checks.append(magnet_transient_check(values, ref[1:], times=times, detail=f"start m = {np.round(m0, 6).tolist()}, e = {np.round(e, 6).tolist()}, "
                                                                                 f"dt = {r.dt:g} τ_N ({r.scheme})"))
    info = {"particles": r.particles_done, "dt": r.dt, "scheme": r.scheme, "seed": seed, "times": times, "lmax": mp.lmax, "start": m0.tolist(),
            "probe": e.tolist(), "solver_means": ref[1:].tolist(), "sampled_means": values.mean(axis=0).tolist(),
            "standard_errors": (values.std(axis=0, ddof=1) / math.sqrt(values.shape[0])).tolist(),
            "covariance": (np.atleast_2d(np.cov(values, rowvar=False)) / values.shape[0]).tolist()}
    return Outcome(checks=checks, info=info, figures={}, timings=timings)


# -- the registry ------------------------------------------------------------------------------
STRATEGIES: dict[str, Strategy] = {
    s.name: s
    for s in (
        Strategy(name="invariant", runs={"so3": _invariant, "so4": _so4_invariant}),
        Strategy(name="transient", runs={"so3": _transient, "so4": _so4_transient}),
        Strategy(name="energy-law", runs={"so3": _energy_law}),
        Strategy(name="heavy-top", runs={"heavy-top": _heavy_top}),
        Strategy(name="exponent-sum", runs={"so3": _exponent_sum}),
        Strategy(name="magnet-ac", runs={"so3": _magnet_ac}),
        Strategy(name="magnet-transient", runs={"so3": _magnet_transient}),
    )
}


def strategy_for(case: Case) -> Strategy:
    """The strategy that validates ``case`` (the rule is in the module docstring)."""
    kind, system = case["validation"]["kind"], case.kind.name
    if case.ac_field is not None and kind != "magnet-ac":
        raise InvalidParameterError(f"{case.origin('system', 'ac_amplitude')}: [validation] kind = {kind!r} validates the static field only and "
                                    "cannot honour the case's AC field ([system] ac_*); use [validation] kind = \"magnet-ac\" (the periodic "
                                    "state, sampler vs solver), or remove the ac_* keys")
    chosen = STRATEGIES[kind]
    if system in chosen.systems:
        return chosen
    own = [s for s in STRATEGIES.values() if system in s.systems]
    if len(own) == 1:
        return own[0]
    needs = " or ".join(f'"{k}"' for name in chosen.systems for k in SYSTEMS[name].case_kinds)
    raise InvalidParameterError(f"{case.source}: [validation] kind = {kind!r} needs [system] kind = {needs}")
