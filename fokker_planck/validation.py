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

import base64
import html
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Sequence

import numpy as np

from .basis import SphereBasis
from .cases import Case
from .errors import InvalidParameterError
from .measures import exact_invariant_density, sphere_quadrature
from .model import HeavyTop, Model
from .problem import FokkerPlanckProblem
from .files import write_json
from .provenance import provenance
from .sde import TimeAverage, VonMisesFisherInitial, sample
from .statistics import (
    BinGrid,
    Check,
    EnergyLaw,
    PolynomialTrend,
    holm,
    ks_energy,
    moment_features,
    moment_reference,
    paired_mean_z,
    pearson_chi2,
    wald_chi2,
)

__all__ = ["validate_case", "validate_cases", "compare_samples", "compare_time_averages", "FAMILY_ALPHA", "rigid_body_uniform_energy_cdf"]

#: family-wise error rate of the statistical checks of one case
FAMILY_ALPHA = 0.01
#: tolerance of the deterministic solver-vs-exact comparison (max relative error)
SOLVER_TOL = 1e-10
#: time averages start after this many relaxation times: the memory of the start is ≤ e^-8
BURN_IN_RELAXATION_TIMES = 8.0


# -- reference quantities of a density given by coefficients --------------------------
class Reference:
    """What the statistics need of a density: moments, bin probabilities, energy law."""

    def __init__(self, *, name: str, x: np.ndarray, lmax: int, radius: float, hamiltonian, degree: int, bins: BinGrid, with_energy: bool = True) -> None:
        self.name = name
        self.x, self.lmax, self.radius = x, lmax, radius
        self.moments = moment_reference(x, lmax, degree, radius)
        self.bin_probs = bins.probabilities(x, lmax, radius)
        self.energy = EnergyLaw(hamiltonian, x, lmax, radius) if with_energy else None


def exact_reference(model: Model, *, degree: int, bins: BinGrid, lmax: int = 64) -> Reference | None:
    """The exact law of docs/maths.md §5 as a Reference (projected at degree ``lmax``: entire functions)."""
    exact = exact_invariant_density(model)
    if exact is None:
        return None
    basis = SphereBasis(lmax=lmax, radius=model.radius, extra_degree=0)
    x = basis.analysis(exact(basis.points))
    return Reference(name="exact", x=x, lmax=lmax, radius=model.radius, hamiltonian=model.hamiltonian, degree=degree, bins=bins)


def compare_samples(points: np.ndarray, ref: Reference, *, hamiltonian, degree: int, bins: BinGrid, label: str, seed: int) -> list[Check]:
    """Independent samples (n, 3) against a reference density: moments, bins, energy law."""
    n = len(points)
    F = moment_features(degree)(points)
    d = F.mean(0) - ref.moments
    cov = np.cov(F.T) / n
    moments = wald_chi2(f"{label}: <Y_lm> (l <= {degree}) vs {ref.name}", d, cov, detail=f"{n} independent samples")
    moments.extra["z_scores"] = (d / np.sqrt(np.diag(cov))).tolist()
    checks = [
        moments,
        pearson_chi2(f"{label}: bins vs {ref.name}", np.bincount(bins.index(points), minlength=bins.nbins).astype(float), ref.bin_probs),
    ]
    if ref.energy is not None:
        checks.append(ks_energy(f"{label}: law of h vs {ref.name} (KS)", hamiltonian.value(points), ref.energy, seed=seed))
    return checks


def compare_time_averages(moments: TimeAverage, occupancy: TimeAverage, ref: Reference, *, degree: int, label: str) -> list[Check]:
    """Per-particle time averages against a reference: Wald χ² with the across-particle covariance."""
    ess_m = float(np.min(moments.effective_sample_size))
    ess_b = float(np.min(occupancy.effective_sample_size))
    cm = wald_chi2(f"{label}: time-averaged <Y_lm> (l <= {degree}) vs {ref.name}", moments.mean - ref.moments, moments.cov,
                   detail=f"{moments.particles} particles; effective sample size >= {ess_m:.0f}")
    # bins sum to 1: drop the last one
    cb = wald_chi2(f"{label}: time-averaged bins vs {ref.name}", (occupancy.mean - ref.bin_probs)[:-1], occupancy.cov[:-1, :-1],
                   detail=f"{occupancy.particles} particles; effective sample size >= {ess_b:.0f}")
    cm.extra["effective_sample_size"] = ess_m
    cm.extra["z_scores"] = ((moments.mean - ref.moments) / np.sqrt(np.diag(moments.cov))).tolist()
    cb.extra["effective_sample_size"] = ess_b
    return [cm, cb]


def rigid_body_uniform_energy_cdf(E: np.ndarray, inertia, radius: float, nodes: int = 4000) -> np.ndarray:
    """P(h < E) under the uniform law on S²_c for h = ½ Σ Π_i²/I_i, I₁ ≠ I₂, by a 1-D integral.

    At height Π₃ = s, h < E ⇔ cos²φ (1/I₁ - 1/I₂) < q(s) with q = (2E - s²/I₃)/(c² - s²) - 1/I₂;
    the fraction of longitudes with cos²φ < t is 1 - (2/π) arccos √t; and dA = c ds dφ.
    """
    I1, I2, I3 = (float(v) for v in inertia)
    c = float(radius)
    # split [-c, c] into panels, each with a Gauss–Legendre rule: the integrand has square-root kinks
    n_panels = 40
    g, w = np.polynomial.legendre.leggauss(max(2, int(nodes) // n_panels))
    panels = np.linspace(-c, c, n_panels + 1)
    E = np.atleast_1d(np.asarray(E, dtype=float))
    out = np.zeros_like(E)
    k = 1.0 / I1 - 1.0 / I2
    for a, b in zip(panels[:-1], panels[1:]):
        s = 0.5 * (b - a) * g + 0.5 * (a + b)
        ws = 0.5 * (b - a) * w
        rho2 = np.maximum(c * c - s * s, 1e-300)
        q = (2 * E[:, None] - s[None, :] ** 2 / I3) / rho2[None, :] - 1.0 / I2
        if k > 0:
            t = q / k
            frac = np.where(t <= 0, 0.0, np.where(t >= 1, 1.0, 1 - 2 / np.pi * np.arccos(np.sqrt(np.clip(t, 0, 1)))))
        else:  # cos²φ·k < q with k < 0  ⇔  cos²φ > q/k
            t = q / k
            frac = np.where(t <= 0, 1.0, np.where(t >= 1, 0.0, 2 / np.pi * np.arccos(np.sqrt(np.clip(t, 0, 1)))))
        out += frac @ ws
    return out / (2 * c)


# -- figures ---------------------------------------------------------------------------
def _figures(out: Path, tag: str, *, problem, x, law, points, ref_exact, energies, moment_checks, convergence):
    from .plotting import plot_density_pair, save
    import matplotlib.pyplot as plt

    figs = {}
    b = problem.basis
    if points is not None and len(points):
        bg = BinGrid(192)
        counts = np.bincount(bg.index(points), minlength=bg.nbins)
        area = 4 * math.pi * b.radius**2 / bg.nbins
        hist_grid = (counts / len(points) / area)[bg.index(b.points.reshape(-1, 3))].reshape(b.nlat, b.nphi)
        figs["density"] = plot_density_pair(b.points, problem.density(x), hist_grid, out / f"{tag}-density.png",
                                             titles=("solver density", f"sampler histogram ({len(points)} samples, 192 bins)"))
    if energies is not None and len(energies):
        fig, ax = plt.subplots(figsize=(6.5, 4))
        ax.hist(energies, bins=law.hist_edges, density=True, alpha=0.45, label=f"sampler ({len(energies)})")
        ctr = 0.5 * (law.hist_edges[1:] + law.hist_edges[:-1])
        ax.plot(ctr, law.hist_density, "k-", lw=1.2, label="solver")
        if ref_exact is not None and ref_exact.energy is not None:
            ax.plot(ctr, ref_exact.energy.hist_density, "r--", lw=1, label="exact law")
        ax.set_xlabel("h")
        ax.set_ylabel("density of h")
        ax.legend()
        figs["energy"] = save(fig, out / f"{tag}-energy.png")
    for chk in moment_checks:
        if "z_scores" in chk.extra:
            fig, ax = plt.subplots(figsize=(7, 3.2))
            z = np.asarray(chk.extra["z_scores"])
            ax.errorbar(np.arange(1, len(z) + 1), z, yerr=1.0, fmt="o", ms=3)
            ax.axhline(0, color="k", lw=0.8)
            ax.set_xlabel("moment index k (l = 1 … L)")
            ax.set_ylabel("(MC - solver) / s.e.")
            ax.set_title(chk.name, fontsize=8)
            figs["moments"] = save(fig, out / f"{tag}-moments.png")
            break
    if convergence:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ls, errs = zip(*convergence)
        ax.semilogy(ls, errs, "o-")
        ax.set_xlabel("lmax")
        ax.set_ylabel("max relative error")
        ax.set_title("solver convergence in lmax")
        figs["convergence"] = save(fig, out / f"{tag}-convergence.png")
    return {k: str(v.name) for k, v in figs.items()}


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
                checks.append(Check(name="solver steady state vs exact law (max relative error)", kind="deterministic", statistic=st.error_vs_exact, dof=None, p_value=None,
                                    tolerance=SOLVER_TOL, passed=bool(st.error_vs_exact < SOLVER_TOL), detail=f"lmax {problem.lmax}, residual {st.residual:.2e}"))
            checks.append(Check(name="solver steady state converged (residual, resolution, truncation error, conditioning)", kind="deterministic",
                                statistic=max(st.residual, st.resolution.tail, st.counters["truncation_error"], st.counters["rounding_sensitivity"]),
                                dof=None, p_value=None, tolerance=st.tolerance, passed=bool(st.converged), detail=st.message))
            spec = problem.spectrum(k=2)
            tau = spec.relaxation_time
            checks.append(Check(name="burn-in covers >= 8 relaxation times (initial bias <= e^-8)", kind="deterministic", statistic=case.burn_in / tau, dof=None,
                                p_value=None, tolerance=BURN_IN_RELAXATION_TIMES, passed=bool(spec.converged and case.burn_in >= BURN_IN_RELAXATION_TIMES * tau),
                                detail=f"burn-in {case.burn_in:g}, relaxation time 1/|Re λ₁| = {tau:.4g} (solver spectrum"
                                       + (")" if spec.converged else f", NOT converged: {spec.message})")))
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
                figures = _figures(out, tag, problem=problem, x=x, law=ref.energy, points=r.final, ref_exact=ref_exact, energies=energies, moment_checks=checks, convergence=convergence)
        elif kind == "transient":
            init = case["initial"]
            if init["kind"] != "von-mises-fisher":
                raise InvalidParameterError(f"{case.source}: a transient validation needs [initial] kind = \"von-mises-fisher\"")
            times = v["times"]
            x0 = problem.initial("von-mises-fisher", mean=init["mean"], kappa=init["kappa"])
            ts = time.perf_counter()
            ev = problem.evolve(x0, t_end=times[-1], output_times=times)
            timings["solver_s"] = time.perf_counter() - ts
            checks.append(Check(name="solver evolution converged (resolution and sign of the densities)", kind="deterministic",
                                statistic=ev.resolution.tail, dof=None, p_value=None, tolerance=ev.resolution.tolerance,
                                passed=bool(ev.converged), detail=ev.message))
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
                figures = _figures(out, tag, problem=problem, x=ev.coefficients, law=ref.energy, points=r.snapshots[max(r.snapshots)], ref_exact=None,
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


#: half-width of the windows around the saddle energy, as a fraction of the range of h
SADDLE_WINDOW = 0.015


def _energy_law_checks(model: Model, energies: np.ndarray, seed: int) -> list[Check]:
    """The exact law of h under the uniform measure (rigid body), with its log singularity.

    Two tests of the iid final energies against the exact CDF F of
    :func:`rigid_body_uniform_energy_cdf`: KS over the whole range, and — since KS has
    little power against a local feature — a Pearson χ² of the counts in three adjacent
    windows of width 2w at the saddle energy s = c²/(2I₂) (s - 3w … s - w, s ± w,
    s + w … s + 3w) and the rest, with cell probabilities from F: the density of h
    diverges like -log|E - s| there, so the middle window holds more mass than its
    neighbours by the amount F gives.
    """
    from scipy import stats

    A, b = model.hamiltonian.quadratic_form()
    if np.any(b != 0) or np.any(A != np.diag(np.diag(A))) or model.dissipation.theta != 0:
        return []
    inertia = 1.0 / np.diag(A)
    c = model.radius
    n = len(energies)
    grid = np.linspace(energies.min(), energies.max(), 4001)
    cdf = rigid_body_uniform_energy_cdf(grid, inertia, c)
    res = stats.kstest(energies, lambda e: np.interp(e, grid, cdf))
    checks = [Check(name="sampler: law of h vs the exact uniform-measure law (KS, 1-D integral)", kind="statistical", statistic=float(res.statistic), dof=None,
                    p_value=float(res.pvalue), detail=f"exact CDF A(E)/(4πc²) from the longitude fraction at each height; n = {n}")]
    inv = np.sort(1.0 / inertia)
    saddle = c * c * inv[1] / 2
    w = SADDLE_WINDOW * c * c * (inv[2] - inv[0]) / 2
    edges = saddle + w * np.array([-3.0, -1.0, 1.0, 3.0])
    F = rigid_body_uniform_energy_cdf(edges, inertia, c)
    probs = np.append(np.diff(F), 1.0 - (F[-1] - F[0]))
    counts = np.append(np.histogram(energies, bins=edges)[0], n - np.count_nonzero((energies >= edges[0]) & (energies < edges[-1]))).astype(float)
    chk = pearson_chi2("sampler: mass of h in three windows at the saddle energy c²/(2I₂) vs the exact law (log singularity)", counts, probs,
                       cells="cells (windows s - 3w…s - w, s ± w, s + w…s + 3w, rest)")
    chk.detail += (f"; s = {saddle:.4f}, w = {w:.4g}; observed/exact window masses "
                   + ", ".join(f"{o / n:.4f}/{q:.4f}" for o, q in zip(counts[:3], probs[:3])))
    checks.append(chk)
    return checks


def _log_fibre_gibbs(G: np.ndarray, ht: HeavyTop, beta: float, *, casimir: float) -> np.ndarray:
    """log ∫ exp(-β h(Π, Γ)) d²p over the fibre Π = cΓ + p, p ⊥ Γ (|Γ| = 1), up to a constant.

    With A = I⁻¹ and an orthonormal basis (e₁, e₂) of Γ⊥: Q = [eᵢ·Aeⱼ], g = [eᵢ·AΓ] c, and
    ∫ exp(-β/2 (c²Γ·AΓ + 2p·g + p·Qp)) d²p = (2π/β) det(Q)^{-1/2} exp(-β/2 (c²Γ·AΓ - g·Q⁻¹g)).
    """
    A = ht.inverse_inertia
    a = np.where(np.abs(G[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    e1 = np.cross(G, a)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(G, e1)
    E = np.stack([e1, e2], axis=1)  # (n, 2, 3)
    Q = np.einsum("nia,ab,njb->nij", E, A, E)
    g = casimir * np.einsum("nia,ab,nb->ni", E, A, G)
    sol = np.linalg.solve(Q, g[..., None])[..., 0]
    quad = casimir**2 * np.einsum("na,ab,nb->n", G, A, G) - np.einsum("ni,ni->n", g, sol)
    return -0.5 * beta * quad - 0.5 * np.log(np.linalg.det(Q)) - beta * ht.mg * G @ ht.chi


def claim_verdict(check: dict) -> str:
    """How a claim came out: "holds", "REFUTED", or "UNDETERMINED" when the model its test
    rests on does not fit the data (the test's p-value then says nothing about the claim)."""
    if check.get("extra", {}).get("undetermined"):
        return "UNDETERMINED"
    return "holds" if check["passed"] else "REFUTED"


def _uniform_limit_claim(snapshots: dict, *, t_start: float) -> tuple[Check, dict]:
    """The claim "the Γ-marginal tends to the uniform law" at θ = 0, as a long-time limit.

    There is no invariant probability law at θ = 0 (the invariant measure of the leaf,
    uniform in Γ times area in the fibre Π ⊥ Γ, is infinite, and |Π| keeps growing), so a
    time average over a finite window is no test of a limit.  Instead: m(t) = ⟨Γ₃⟩(t) at
    the snapshot times t ≥ ``t_start``, with the covariance across times from the
    per-particle values (the same particles at every time), is fitted by generalised least
    squares (:class:`PolynomialTrend`) as m = a + b u + c u² in the clock u = 1/⟨|Π|²⟩(t).
    Why that clock: a law spread over the leaf at energy E ≫ mg has
    ⟨Γ₃⟩ = -mg⟨Γ₃²⟩/E + O(E⁻²) (the fibre over Γ has area ∝ E - mgΓ·χ + O(1)), and E grows
    like ⟨|Π|²⟩; the u² term is the next order, and keeps the extrapolation honest over a
    short window (a wide interval) where the first order alone is not yet exact.  u is
    measured to a relative s.e. ~ 1/√N (neglected).  The claim is a = lim ⟨Γ₃⟩ = 0:
    z = a / s.e.(a).  The first-order fit and the fit in 1/t are reported beside it.
    """
    from scipy import stats

    times = sorted(t for t in snapshots if t >= t_start - 1e-9)
    if len(times) < 4:
        raise InvalidParameterError(f"the θ = 0 heavy-top claim needs >= 4 snapshot times from the burn-in {t_start:g} on, got {times}")
    G3 = np.stack([snapshots[t][:, 5] for t in times], axis=1)
    P2 = np.stack([np.sum(snapshots[t][:, :3] ** 2, axis=1) for t in times], axis=1)
    n = G3.shape[0]
    m, cov = G3.mean(0), np.cov(G3.T) / n
    u = 1.0 / P2.mean(0)
    f = PolynomialTrend.fit(u, m, cov, degree=2)
    first = PolynomialTrend.fit(u, m, cov, degree=1)
    in_t = PolynomialTrend.fit(1.0 / np.array(times), m, cov, degree=1)
    z = f.a / f.a_se
    fit_note = "the trend model fits" if f.gof_p > 0.01 else "the trend model does NOT fit (extrapolation not trusted)"
    claim = Check(name="paper claim (Thm 2.5, §6.3): Γ-marginal tends to the uniform law at θ = 0; lim <Γ₃>(t) = 0 (GLS trend in 1/<|Π|²>, z of the limit)",
                  kind="claim", statistic=float(z), dof=None, p_value=float(2 * stats.norm.sf(abs(z))),
                  detail=(f"{n} particles at t = {', '.join(f'{x:g}' for x in times)}: <Γ₃> from {m[0]:.4f} ± {math.sqrt(cov[0, 0]):.4f} "
                          f"to {m[-1]:.4f} ± {math.sqrt(cov[-1, -1]):.4f}, <|Π|²> from {1 / u[0]:.3g} to {1 / u[-1]:.3g}; "
                          f"extrapolated limit a = {f.a:.4f} ± {f.a_se:.4f} (a + b u + c u², u = 1/<|Π|²>); {fit_note} (χ² = {f.gof_chi2:.3g}, {f.gof_dof} dof, p = {f.gof_p:.2g}); "
                          f"first order a + b u: a = {first.a:.4f} ± {first.a_se:.4f} (fit p = {first.gof_p:.2g}); a + b/t: a = {in_t.a:.4f} ± {in_t.a_se:.4f} (fit p = {in_t.gof_p:.2g})"),
                  extra={"limit": f.a, "limit_se": f.a_se, "gof_p": f.gof_p, "undetermined": bool(f.gof_p <= 0.01)})
    trend = {"times": times, "mean_gamma3": m.tolist(), "se_gamma3": np.sqrt(np.diag(cov)).tolist(), "mean_Pi2": P2.mean(0).tolist(),
             "fits": {"a + b u + c u^2, u = 1/<|Pi|^2>": asdict(f), "a + b u": asdict(first), "a + b/t": asdict(in_t)}}
    return claim, trend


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
    g2, pg = ht.casimirs(X)
    checks = [Check(name="Casimirs |Γ|² = 1 and Π·Γ = 1 kept (max deviation)", kind="deterministic", statistic=float(max(np.abs(g2 - 1).max(), np.abs(pg - 1).max())),
                    dof=None, p_value=None, tolerance=1e-10, passed=bool(max(np.abs(g2 - 1).max(), np.abs(pg - 1).max()) < 1e-10))]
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
            worst = 0.0
            for t, Xt in r.snapshots.items():
                bound = ht.momentum_bound(t)  # the uniform start has |Π₀| = |Γ| = 1
                worst = max(worst, float(np.max(np.linalg.norm(Xt[:, :3], axis=1)) - bound))
            checks.append(Check(name="|Π(t)| ≤ |Π₀| + mg|χ||Γ| t on every path (paper §6.3)", kind="deterministic", statistic=worst, dof=None, p_value=None, tolerance=1e-9,
                                passed=bool(worst <= 1e-9), detail="largest excess of |Π| over the bound at the snapshot times"))
    else:
        # stationarity of the sampled law between the end of the burn-in and t_end, so that
        # the claim below is tested against an invariant law and not a transient
        h0, h1 = ht.energy(r.snapshots[min(r.snapshots, key=lambda t: abs(t - case.burn_in))]), ht.energy(X)
        checks.append(paired_mean_z(f"stationarity: <h> at t = {case.burn_in:g} vs t = {t_end:g} (paired z of h(t_end) - h(burn-in) per particle)", h0, h1,
                                    detail=f"<h> = {h0.mean():.5g} and {h1.mean():.5g}"))
        sig = ht.sigma
        S = sig.T @ sig
        s2 = np.trace(S) / 3
        kappa = 2 * ht.theta * ht.mg * np.linalg.norm(ht.chi) / s2
        pts, w = sphere_quadrature(n=64)
        mu = -ht.chi / np.linalg.norm(ht.chi)
        dens = np.exp(kappa * (pts @ mu - 1))
        dens /= np.sum(w * dens)
        ref = (w * dens) @ feats(pts)
        checks.append(wald_chi2(f"paper §3 claim: Γ-marginal ∝ exp(-2θ mg Γ·χ/σ²) (κ = {kappa:.3g}); time-averaged <Y_lm(Γ)>", mom.mean - ref, mom.cov, kind="claim",
                                detail=f"{mom.particles} particles from t = {case.burn_in:g}; σ² taken as tr(S)/3; time-averaged <Γ> = {mean_gamma}, "
                                       f"claimed {np.round((w * dens) @ pts, 4).tolist()}"))
        # the Γ-marginal the joint Gibbs law exp(-βh) on the orbit would have (β = 2θ/σ²): the
        # fibre Π = (Π·Γ)Γ + p, p ⊥ Γ, integrated in closed form (a 2-D Gaussian integral)
        beta = 2 * ht.theta / s2
        gdens = np.exp(_log_fibre_gibbs(pts, ht, beta, casimir=1.0) - np.log(np.sum(w * np.exp(_log_fibre_gibbs(pts, ht, beta, casimir=1.0)))))
        checks.append(wald_chi2("Γ-marginal of the joint Gibbs law exp(-2θh/σ²) on the orbit; time-averaged <Y_lm(Γ)>", mom.mean - (w * gdens) @ feats(pts), mom.cov, kind="claim",
                                detail=f"is the joint law Gibbs?  that law's <Γ> = {np.round((w * gdens) @ pts, 4).tolist()}"))
    info.update({"particles": r.particles_done, "dt": r.dt, "t_end": r.t_end, "scheme": r.scheme, "seed": mc["seed"], "burn_in": case.burn_in,
                 "mean_abs_Pi_at": {f"{t:g}": float(np.mean(np.linalg.norm(Xt[:, :3], axis=1))) for t, Xt in r.snapshots.items()}})
    if out is not None:
        import matplotlib.pyplot as plt

        from .plotting import save

        fig, ax = plt.subplots(figsize=(6.5, 4))
        shown = sorted(r.snapshots)
        shown = [shown[i] for i in sorted({round(j * (len(shown) - 1) / 4) for j in range(5)})]  # at most five times
        for t in shown:
            Xt = r.snapshots[t]
            line = ax.hist(np.sum(Xt[:, :3] ** 2, axis=1), bins=80, density=True, histtype="step", label=f"t = {t:g}")[2][0]
            bound = ht.momentum_bound(t) ** 2  # |Π₀| = 1 for the uniform start
            ax.axvline(bound, color=line.get_edgecolor(), ls=":", lw=1)
        ax.plot([], [], "k:", lw=1, label="(|Π₀| + mg|χ| t)², §6.3 bound")
        ax.set_xscale("log")
        ax.set_xlabel("|Π|²")
        ax.set_ylabel("density")
        ax.set_title(f"{case.name}: law of |Π|² against time")
        ax.legend(fontsize=8)
        figures["momentum"] = save(fig, out / f"{tag}-momentum.png").name
    return checks, info, figures


# -- several cases and the report --------------------------------------------------------
def figure_tags(names: Sequence[str]) -> list[str]:
    """One tag per case, unique within a report: the name, then name-2, name-3, … in order
    for repeated names (two case files a/x.toml and b/x.toml), skipping any tag in use."""
    taken = set(names)
    seen: set[str] = set()
    tags = []
    for name in names:
        tag, k = name, 1
        while tag in seen or (k > 1 and tag in taken):
            k += 1
            tag = f"{name}-{k}"
        seen.add(tag)
        tags.append(tag)
    return tags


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
        _write_reports(out, results, mode, made_by)  # after every case: finished work is never lost
    return _write_reports(out, results, mode, made_by)


def _report_wide_holm(results: list[dict]) -> None:
    """One family for the whole report: the exit status is one decision, so its false-alarm
    rate is held at FAMILY_ALPHA over all statistical checks of all cases (claims apart)."""
    for kinds in (("statistical",), ("claim",)):
        pairs = [(d, Check(**d)) for r in results for d in r["checks"] if d["kind"] in kinds]
        holm([c for _, c in pairs], alpha=FAMILY_ALPHA, kinds=kinds)
        for d, c in pairs:
            d["passed"] = c.passed
            d["extra"]["holm_threshold"] = c.extra["holm_threshold"]
    n_stat = sum(d["kind"] == "statistical" for r in results for d in r["checks"])
    for r in results:
        r["passed"] = all(d["passed"] for d in r["checks"] if d["kind"] != "claim")
        r["multiple_testing"] = f"Holm over the {n_stat} statistical checks of the report"


def _write_reports(out: Path, results: list, mode: str, made_by: dict) -> dict:
    report = {"passed": all(r["passed"] for r in results), "mode": mode, "cases": results, "provenance": made_by,
              "family_alpha": FAMILY_ALPHA,
              "multiple_testing": "Holm step-down over all statistical checks of the report (the paper's claims are a separate family)"}
    write_json(out / "report.json", report)
    tmp = out / ".report.html.tmp"
    tmp.write_text(_html(report, out))
    tmp.replace(out / "report.html")
    return report


def _fmt(v, digits=4):
    if v is None:
        return "—"
    if isinstance(v, float):
        if v == 0 or (1e-3 <= abs(v) < 1e5):
            return f"{v:.{digits}g}"
        return f"{v:.{digits - 1}e}"
    return html.escape(str(v))


def _html(report: dict, out: Path) -> str:
    prov = report["provenance"]
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>fokker_planck validation report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}table{border-collapse:collapse;font-size:13px}"
        "td,th{border:1px solid #ccc;padding:3px 6px}th{background:#eee}.pass{color:#070;font-weight:bold}.fail{color:#b00;font-weight:bold}"
        ".claim{color:#a60;font-weight:bold}img{max-width:100%}pre{background:#f6f6f6;padding:6px;font-size:12px;overflow-x:auto}</style></head><body>",
        "<h1>fokker_planck: invariant-measure validation</h1>",
        f"<p>Overall: <span class='{'pass' if report['passed'] else 'fail'}'>{'PASS' if report['passed'] else 'FAIL'}</span> — mode <b>{report['mode']}</b>; "
        f"the statistical checks of the whole report are one Holm family at family-wise α = {report['family_alpha']} "
        "(the paper's claims are a family of their own).</p>",
        "<h2>Provenance</h2><table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in prov.items()) + "</table>",
    ]
    for r in report["cases"]:
        ok = r["passed"]
        parts.append(f"<h2>{html.escape(r['case'])}: <span class='{'pass' if ok else 'fail'}'>{'PASS' if ok else 'FAIL'}</span></h2>")
        parts.append(f"<p>case file <code>{html.escape(r['case_file'])}</code>; timings (s): {html.escape(json.dumps({k: round(v, 2) for k, v in r['timings_s'].items()}))}</p>")
        parts.append("<table><tr><th>check</th><th>kind</th><th>statistic</th><th>dof</th><th>p-value</th><th>Holm threshold / tolerance</th><th>verdict</th><th>detail</th></tr>")
        for c in r["checks"]:
            if c["kind"] == "claim":
                verdict = f"<span class='claim'>{claim_verdict(c)}</span>"
            else:
                verdict = f"<span class='{'pass' if c['passed'] else 'fail'}'>{'pass' if c['passed'] else 'FAIL'}</span>"
            thr = c["tolerance"] if c["kind"] == "deterministic" else c["extra"].get("holm_threshold")
            parts.append(f"<tr><td>{html.escape(c['name'])}</td><td>{c['kind']}</td><td>{_fmt(c['statistic'])}</td><td>{_fmt(c['dof'])}</td>"
                         f"<td>{_fmt(c['p_value'])}</td><td>{_fmt(thr)}</td><td>{verdict}</td><td>{html.escape(c['detail'])}</td></tr>")
        parts.append("</table>")
        if r["claims"]:
            parts.append("<p><i>Claims are tests of statements of the paper, reported as they come out; they do not decide the case's verdict.</i></p>")
        for key, fname in r["figures"].items():
            data = base64.b64encode((out / fname).read_bytes()).decode()
            parts.append(f"<h3>{html.escape(key)}</h3><img alt='{html.escape(key)}' src='data:image/png;base64,{data}'>")
        parts.append("<details><summary>parameters, sample sizes, seeds</summary><pre>" + html.escape(json.dumps({"info": r["info"], "parameters": r["parameters"], "system": r["system"]}, indent=1, default=str)) + "</pre></details>")
    parts.append("</body></html>")
    return "\n".join(parts)
