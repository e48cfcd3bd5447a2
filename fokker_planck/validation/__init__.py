"""Invariant-measure validation: the spectral solver against the sampler against the exact law.

:func:`validate_case` runs one case (a :class:`~fokker_planck.cases.Case`) in a mode
("quick" for the test suite, "full" for paper-size runs) and returns its checks, Holm-
controlled within the case; :func:`validate_cases` runs several and makes all statistical
checks of the report one Holm family (the exit status is one decision, so its false-alarm
rate is held at :data:`FAMILY_ALPHA`), then writes ``report.json``, a self-contained
``report.html`` and the PNG figures.  Statistics are those of :mod:`fokker_planck.statistics`.

Kinds of case ([validation] kind):
  invariant   steady state: solver vs exact (deterministic), time-averaged sampler
              moments and bins vs solver and vs exact, KS of the energy of the final states;
  transient   from a von Mises–Fisher bump: at each time, iid samples vs the evolved density;
  energy-law  uniform law (θ = 0): KS of h against the exact law of h, whose density has
              a log singularity at the saddle energy c²/(2I₂) (rigid body);
  heavy-top   sampler only: Casimirs, the Γ-marginal (uniform at θ = 0; the paper's Gibbs
              claim with dissipation) and the linear bound on |Π| (paper §6.3).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ..cases import Case
from ..errors import InvalidParameterError
from ..model import HeavyTop, Model
from ..problem import FokkerPlanckProblem
from ..provenance import provenance
from ..sde import TimeAverage, VonMisesFisherInitial, sample
from ..statistics import BinGrid, Check, holm, ks_energy, moment_features
from .checks import (
    FAMILY_ALPHA, SADDLE_WINDOW, SOLVER_TOL, _energy_law_checks, _uniform_limit_claim, burn_in_check, casimirs_check, claim_verdict, compare_samples,
    compare_time_averages, evolution_check, gamma_marginal_claims, momentum_bound_check, solver_vs_exact_check, stationarity_check, steady_state_check,
)
from .figures import case_figures, momentum_figure
from .references import Reference, exact_reference, heavy_top_gamma_laws, rigid_body_uniform_energy_cdf
from .report import _report_wide_holm, figure_tags, write_report

__all__ = ["validate_case", "validate_cases", "compare_samples", "compare_time_averages", "FAMILY_ALPHA", "rigid_body_uniform_energy_cdf",
           "Reference", "claim_verdict", "figure_tags", "SADDLE_WINDOW"]


# -- one case ------------------------------------------------------------------------
def validate_case(case: Case, *, mode: str = "quick", out: Path | None = None, tag: str | None = None) -> dict:
    """Run the checks of one case; returns a JSON-ready dict (checks, parameters, timings).

    Figures are written to ``out`` (none if None) as ``{tag}-*.png``; ``tag`` defaults to the
    case name (:func:`validate_cases` makes it unique within a report).
    """
    if mode not in ("quick", "full"):
        raise InvalidParameterError(f"mode must be 'quick' or 'full', got {mode!r}")
    case = case.with_mode(mode)
    v, mc = case["validation"], case["monte-carlo"]
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    checks: list[Check] = []
    figures: dict = {}
    info: dict = {}
    seed = mc["seed"]
    tag = case.name if tag is None else tag
    if case.is_heavy_top:
        checks, info, figures = _heavy_top(case, out, tag)
    else:
        model: Model = case.system
        degree, bins = v["degree"], BinGrid(v["bins"])
        problem = FokkerPlanckProblem(model, lmax=case["solver"]["lmax"])
        kind = v["kind"]
        if kind in ("invariant", "energy-law"):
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
            feats = moment_features(degree)
            accs = [lambda: TimeAverage(feats, t_start=case.burn_in, name="moments"), lambda: TimeAverage(bins.one_hot, t_start=case.burn_in, name="bins")]
            ts = time.perf_counter()
            r = sample(model, particles=mc["particles"], dt=mc["dt"], t_end=case.mc_t_end, seed=seed, scheme=mc["scheme"], accumulators=accs,
                       record_every=v["record_every"], block=mc["block"], workers=mc["workers"])
            timings["sampler_s"] = time.perf_counter() - ts
            mom, occ = r.accumulators
            for reference in [ref] + ([ref_exact] if ref_exact is not None else []):
                checks += compare_time_averages(mom, occ, reference, degree=degree, label="sampler")
            energies = model.hamiltonian.value(r.final)
            checks.append(ks_energy("sampler final states: law of h vs solver (KS)", energies, ref.energy, seed=seed))
            if kind == "energy-law":
                checks += _energy_law_checks(model, energies, seed)
            info.update(particles=r.particles_done, steps=r.steps, dt=r.dt, t_end=r.t_end, burn_in=case.burn_in, scheme=r.scheme, seed=seed,
                        effective_sample_size=float(np.min(mom.effective_sample_size)), lmax=problem.lmax, exact_law=None if problem.exact is None else problem.exact.describe())
            if out is not None:
                figures = case_figures(out, tag, problem=problem, x=x, law=ref.energy, points=r.final, ref_exact=ref_exact, energies=energies, moment_checks=checks, convergence=convergence)
        elif kind == "transient":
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
        else:
            raise InvalidParameterError(f"{case.source}: [validation] kind = {kind!r} needs [system] kind = \"heavy-top\"")
    holm(checks, alpha=FAMILY_ALPHA)
    holm(checks, alpha=FAMILY_ALPHA, kinds=("claim",))  # the paper's claims: a family of their own
    validation_checks = [c for c in checks if c.kind != "claim"]
    return {
        "case": case.name,
        "tag": tag,
        "case_file": case.source,
        "mode": mode,
        "passed": all(c.passed for c in validation_checks),
        "checks": [c.as_dict() for c in checks],
        "claims": [c.name for c in checks if c.kind == "claim"],
        "family_alpha": FAMILY_ALPHA,
        "solver_tolerance": SOLVER_TOL,
        "info": info,
        "parameters": case.sections,
        "system": case.system.describe(),
        "timings_s": {**timings, "total": time.perf_counter() - t0},
        "figures": figures,
    }


def _heavy_top(case: Case, out: Path | None, tag: str) -> tuple[list[Check], dict, dict]:
    ht: HeavyTop = case.system
    mc, v = case["monte-carlo"], case["validation"]
    degree = v["degree"]
    t_end = case.mc_t_end
    times = sorted({t for t in v["times"] if t < t_end} | {case.burn_in, t_end})
    feats = moment_features(degree)
    accs = [lambda: TimeAverage(lambda X: feats(X[:, 3:]), t_start=case.burn_in, name="gamma-moments"),
            lambda: TimeAverage(lambda X: X[:, 3:], t_start=case.burn_in, name="gamma-mean")]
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
    return checks, info, figures


# -- several cases ------------------------------------------------------------------------
def validate_cases(cases: Sequence[Case], *, out: Path, mode: str = "quick", progress: bool = False, figures: bool = True) -> dict:
    """Validate each case, then write ``report.json`` and ``report.html`` (with the figures,
    unless ``figures`` is False) to ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    made_by = provenance()  # at the start: the revision of the code that runs, not of the tree at the end
    results = []
    tags = figure_tags([c.name for c in cases])
    for i, (case, tag) in enumerate(zip(cases, tags)):
        if progress:
            print(f"[{i + 1}/{len(cases)}] {case.name} ({mode})", flush=True, file=sys.stderr)
        results.append(validate_case(case, mode=mode, out=out if figures else None, tag=tag))
        _report_wide_holm(results)
        write_report(out, results, mode, made_by)  # after every case: finished work is never lost
    return write_report(out, results, mode, made_by)
