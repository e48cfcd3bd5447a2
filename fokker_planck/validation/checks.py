"""The comparisons: samples, time averages and solver results turned into
:class:`~fokker_planck.validation.statistics.Check` objects, and the paper's claims as tests.

Statistical checks (one Holm family per case, then per report, at :data:`FAMILY_ALPHA`):
  :func:`compare_samples`        iid samples vs a :class:`~.references.Reference`: moments, bins, law of h;
  :func:`compare_time_averages`  per-particle time averages vs a Reference (across-particle covariance);
  :func:`_energy_law_checks`     the energy of iid samples vs the exact uniform-measure law of h;
  :func:`stationarity_check`     ⟨h⟩ at the end of the burn-in vs at the end (paired z).
Deterministic checks (a tolerance): the solver's steady state and evolution, the burn-in
against the relaxation time, the heavy top's Casimirs and its momentum bound.
Claims (a family of their own; they do not decide a verdict, see :func:`claim_verdict`):
the heavy top's Γ-marginals (:func:`gamma_marginal_claims`) and its uniform limit at θ = 0
(:func:`_uniform_limit_claim`).
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from fokker_planck.errors import InvalidParameterError
from fokker_planck.systems.model import HeavyTop, Model
from fokker_planck.sampling.sde import TimeAverage
from fokker_planck.validation.statistics import BinGrid, Check, PolynomialTrend, ks_energy, moment_features, paired_mean_z, pearson_chi2, wald_chi2
from fokker_planck.validation.references import GammaLaws, Reference, rigid_body_uniform_energy_cdf

__all__ = [
    "FAMILY_ALPHA", "SOLVER_TOL", "BURN_IN_RELAXATION_TIMES", "SADDLE_WINDOW",
    "compare_samples", "compare_time_averages", "stationarity_check",
    "solver_vs_exact_check", "steady_state_check", "burn_in_check", "evolution_check", "casimirs_check", "momentum_bound_check",
    "gamma_marginal_claims", "claim_verdict", "z_check", "magnet_harmonics_check", "magnet_transient_check",
]

#: family-wise error rate of the statistical checks of one case
FAMILY_ALPHA = 0.01
#: tolerance of the deterministic solver-vs-exact comparison (max relative error)
SOLVER_TOL = 1e-10
#: time averages start after this many relaxation times: the memory of the start is ≤ e^-8
BURN_IN_RELAXATION_TIMES = 8.0


# -- deterministic checks -----------------------------------------------------------------
def solver_vs_exact_check(st, *, lmax: int) -> Check:
    """The solver's steady state ``st`` (a :class:`~fokker_planck.spectral.sphere.steady.SteadyStateResult`) against the exact law."""
    return Check(name="solver steady state vs exact law (max relative error)", kind="deterministic", statistic=st.error_vs_exact, dof=None, p_value=None,
                 tolerance=SOLVER_TOL, passed=bool(st.error_vs_exact < SOLVER_TOL), detail=f"lmax {lmax}, residual {st.residual:.2e}")


def steady_state_check(st) -> Check:
    """A :class:`~fokker_planck.spectral.sphere.steady.SteadyStateResult`'s own ``converged`` (residual, resolution, truncation error, conditioning)."""
    return Check(name="solver steady state converged (residual, resolution, truncation error, conditioning)", kind="deterministic",
                 statistic=max(st.residual, st.resolution.tail, st.counters["truncation_error"], st.counters["rounding_sensitivity"]),
                 dof=None, p_value=None, tolerance=st.tolerance, passed=bool(st.converged), detail=st.message)


def burn_in_check(burn_in: float, spec) -> Check:
    """The burn-in against the relaxation time 1/|Re λ₁| of ``spec`` (a :class:`~fokker_planck.spectral.sphere.spectrum.SpectrumResult`): the initial bias is ≤ e^-8."""
    tau = spec.relaxation_time
    return Check(name="burn-in covers >= 8 relaxation times (initial bias <= e^-8)", kind="deterministic", statistic=burn_in / tau, dof=None,
                 p_value=None, tolerance=BURN_IN_RELAXATION_TIMES, passed=bool(spec.converged and burn_in >= BURN_IN_RELAXATION_TIMES * tau),
                 detail=f"burn-in {burn_in:g}, relaxation time 1/|Re λ₁| = {tau:.4g} (solver spectrum"
                        + (")" if spec.converged else f", NOT converged: {spec.message})"))


def evolution_check(ev) -> Check:
    """An :class:`~fokker_planck.spectral.sphere.evolution.EvolutionResult`'s own ``converged`` (resolution and sign of the densities)."""
    return Check(name="solver evolution converged (resolution and sign of the densities)", kind="deterministic",
                 statistic=ev.resolution.tail, dof=None, p_value=None, tolerance=ev.resolution.tolerance,
                 passed=bool(ev.converged), detail=ev.message)


def casimirs_check(ht: HeavyTop, X: np.ndarray) -> Check:
    """The heavy top's Casimirs |Γ|² = 1 and Π·Γ = 1 on the states ``X`` (n, 6), to 1e-10."""
    g2, pg = ht.casimirs(X)
    return Check(name="Casimirs |Γ|² = 1 and Π·Γ = 1 kept (max deviation)", kind="deterministic", statistic=float(max(np.abs(g2 - 1).max(), np.abs(pg - 1).max())),
                 dof=None, p_value=None, tolerance=1e-10, passed=bool(max(np.abs(g2 - 1).max(), np.abs(pg - 1).max()) < 1e-10))


def momentum_bound_check(ht: HeavyTop, snapshots: dict) -> Check:
    """|Π(t)| ≤ |Π₀| + mg|χ||Γ| t (paper §6.3, without Γ-noise) on every path at the snapshot times, to 1e-9."""
    worst = 0.0
    for t, Xt in snapshots.items():
        bound = ht.momentum_bound(t)  # the uniform start has |Π₀| = |Γ| = 1
        worst = max(worst, float(np.max(np.linalg.norm(Xt[:, :3], axis=1)) - bound))
    return Check(name="|Π(t)| ≤ |Π₀| + mg|χ||Γ| t on every path (paper §6.3)", kind="deterministic", statistic=worst, dof=None, p_value=None, tolerance=1e-9,
                 passed=bool(worst <= 1e-9), detail="largest excess of |Π| over the bound at the snapshot times")


# -- statistical checks -------------------------------------------------------------------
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


def stationarity_check(h0: np.ndarray, h1: np.ndarray, *, t0: float, t1: float) -> Check:
    """The energies (n,) of the same particles at t0 (end of the burn-in) and t1: paired z of ⟨h(t1) - h(t0)⟩."""
    return paired_mean_z(f"stationarity: <h> at t = {t0:g} vs t = {t1:g} (paired z of h(t_end) - h(burn-in) per particle)", h0, h1,
                         detail=f"<h> = {h0.mean():.5g} and {h1.mean():.5g}")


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


# -- the paper's claims ---------------------------------------------------------------------
def gamma_marginal_claims(mom: TimeAverage, laws: GammaLaws, *, degree: int, burn_in: float, mean_gamma: list) -> list[Check]:
    """Time-averaged ⟨Y_lm(Γ)⟩ (l ≤ degree) against the two Γ-marginals of ``laws``: Wald χ² claims."""
    feats = moment_features(degree)
    pts, w, dens, gdens = laws.points, laws.weights, laws.claimed, laws.gibbs
    ref = (w * dens) @ feats(pts)
    return [
        wald_chi2(f"paper §3 claim: Γ-marginal ∝ exp(-2θ mg Γ·χ/σ²) (κ = {laws.kappa:.3g}); time-averaged <Y_lm(Γ)>", mom.mean - ref, mom.cov, kind="claim",
                  detail=f"{mom.particles} particles from t = {burn_in:g}; σ² taken as tr(S)/3; time-averaged <Γ> = {mean_gamma}, "
                         f"claimed {np.round((w * dens) @ pts, 4).tolist()}"),
        wald_chi2("Γ-marginal of the joint Gibbs law exp(-2θh/σ²) on the orbit; time-averaged <Y_lm(Γ)>", mom.mean - (w * gdens) @ feats(pts), mom.cov, kind="claim",
                  detail=f"is the joint law Gibbs?  that law's <Γ> = {np.round((w * gdens) @ pts, 4).tolist()}"),
    ]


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


# -- S² × S² (the SO(4) rigid body) ---------------------------------------------------------
def so4_steady_state_check(st) -> Check:
    """An :class:`~fokker_planck.spectral.sphere_pair.solver.SO4SteadyStateResult`'s own ``converged`` (Krylov residual, tails, truncation)."""
    worst = max([st.residual, *st.tails] + ([st.truncation_error] if st.truncation_error is not None else []))
    return Check(name="solver steady state converged (residual, per-sphere tails, truncation error)", kind="deterministic", statistic=worst,
                 dof=None, p_value=None, tolerance=st.tolerance, passed=bool(st.converged), detail=st.message)


def so4_solver_vs_exact_check(st) -> Check:
    """The SO(4) steady state against the exact law (relative L² error on S² × S²)."""
    return Check(name="solver steady state vs exact law (relative L² error)", kind="deterministic", statistic=st.error_vs_exact, dof=None,
                 p_value=None, tolerance=SOLVER_TOL, passed=bool(st.error_vs_exact < SOLVER_TOL), detail=f"lmax {st.lmax} per sphere, residual {st.residual:.2e}")


def orbit_check(system, X: np.ndarray, *, tol: float = 1e-10) -> Check:
    """The orbit's invariants (:meth:`fokker_planck.geometry.orbits.Orbit.invariants`) kept on the states X, relative to their values."""
    orbit = system.orbit
    want = np.array(orbit.invariant_values())
    dev = float(np.max(np.abs(orbit.invariants(X) - want) / want))
    return Check(name=f"orbit kept: {', '.join(orbit.invariant_names)} (max relative deviation)", kind="deterministic", statistic=dev,
                 dof=None, p_value=None, tolerance=tol, passed=bool(dev < tol))


def product_moment_check(name: str, mean: np.ndarray, cov: np.ndarray, expected: np.ndarray, *, degree: int) -> Check:
    """Wald χ² of the sampled means of B_k(n₊)B_k'(n₋) (degree ≤ ``degree``) against their expectations."""
    return wald_chi2(name, mean - expected, cov, detail=f"products of real harmonics of degree <= {degree} on each sphere")


# -- magnets: the sampler's ⟨m·e⟩ against the solver --------------------------------------
def z_check(name: str, value: float, standard_error: float, expected: float, *, detail: str = "") -> Check:
    """Two-sided z-test of a sampled mean ``value`` (CLT ``standard_error``) against ``expected``."""
    from scipy import stats

    z = (value - expected) / standard_error if standard_error > 0 else (0.0 if value == expected else math.inf)
    return Check(name=name, kind="statistical", statistic=float(z), dof=None, p_value=float(2 * stats.norm.sf(abs(z))),
                 detail=(detail + "; " if detail else "") + f"sampled {value:.6g} ± {standard_error:.2g} (s.e.), expected {expected:.6g}",
                 extra={"sampled": float(value), "standard_error": float(standard_error), "expected": float(expected)})


def magnet_harmonics_check(mean: np.ndarray, cov: np.ndarray, expected: np.ndarray, *, detail: str = "", probes: str = "m·e") -> Check:
    """Wald χ² of the sampled Fourier features of ⟨m·e_j⟩(t) over whole periods — (f₀, 2 Re f₁, -2 Im f₁, …, -2 Im f_K),
    each a block over the F probes e_j, the order of :class:`~fokker_planck.sampling.sde.HarmonicAverage` — against the solver's
    harmonics ``expected`` (K + 1,) complex for one probe or (K + 1, F) (:class:`~fokker_planck.magnets.PeriodicStateResult`:
    e_j·m_k).  ``probes`` names them in the check's name."""
    expected = np.asarray(expected, dtype=complex)
    if expected.ndim == 1:
        expected = expected[:, None]
    want = np.concatenate([expected[0].real] + [part for k in range(1, expected.shape[0]) for part in (2 * expected[k].real, -2 * expected[k].imag)])
    K = expected.shape[0] - 1
    return wald_chi2(f"sampler vs solver periodic state: <{probes}> mean and harmonics 1..{K} (in-phase and out-of-phase), Wald χ²",
                     np.asarray(mean) - want, cov, detail=detail)


def magnet_transient_check(values: np.ndarray, expected: np.ndarray, *, times, detail: str = "") -> Check:
    """Wald χ² of the sample means of m·e at several times (``values`` (n, T), the same n independent paths at every
    time, so the covariance across times is that of the per-path values / n) against the solver's ⟨m·e⟩(t) (T,)."""
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    cov = np.atleast_2d(np.cov(values, rowvar=False)) / n
    d = values.mean(axis=0) - np.asarray(expected, dtype=float)
    chk = wald_chi2(f"sampler vs solver transient: <m·e>(t) at t = {', '.join(f'{t:g}' for t in times)} (Wald χ²)", d, cov,
                    detail=(detail + "; " if detail else "") + f"{n} independent paths; sampled " + ", ".join(f"{v:.5f}" for v in values.mean(axis=0))
                    + "; solver " + ", ".join(f"{v:.5f}" for v in expected))
    chk.extra["z_scores"] = (d / np.sqrt(np.diag(cov))).tolist()
    return chk
