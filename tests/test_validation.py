"""The validation: exact references, multiple testing, power against wrong models, every case in quick mode."""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.systems.model import LEVI_CIVITA
from fokker_planck.io.cases import apply_overrides, load_case
from fokker_planck.sampling.sde import TimeAverage
from fokker_planck.validation.statistics import BinGrid, Check, holm, ks_energy, moment_features
from fokker_planck.validation import Reference, compare_time_averages, rigid_body_uniform_energy_cdf, validate_cases

from .conftest import mc_seed

CASES = sorted((Path(__file__).resolve().parent.parent / "validation" / "cases").glob("*.toml"))


def _paper():
    return fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))


def test_bin_probabilities_are_exact():
    """Against a per-bin product Gauss rule of the exact Gibbs density (entire: spectral)."""
    m = _paper()
    p = fp.FokkerPlanckProblem(m, lmax=32)
    x = p.steady_state().coefficients
    bins = BinGrid(24)
    probs = bins.probabilities(x, 32, 1.0)
    g, w = np.polynomial.legendre.leggauss(60)
    ref = []
    for b in range(bins.nz):
        za, zb = bins.z_edges[b : b + 2]
        z, wz = 0.5 * (zb - za) * g + 0.5 * (za + zb), 0.5 * (zb - za) * w
        for s in range(bins.nphi):
            a, c = bins.phi_edges[s : s + 2]
            ph, wp = 0.5 * (c - a) * g + 0.5 * (a + c), 0.5 * (c - a) * w
            Z, PH = np.meshgrid(z, ph, indexing="ij")
            st = np.sqrt(1 - Z**2)
            ref.append(np.sum(np.outer(wz, wp) * p.exact(np.stack([st * np.cos(PH), st * np.sin(PH), Z], -1))))
    assert np.max(np.abs(probs - np.array(ref))) < 1e-14
    uni = bins.probabilities(p.initial("uniform"), 32, 1.0)
    assert np.allclose(uni, 1 / 24, rtol=0, atol=1e-15)


def test_holm_step_down():
    ps = [0.001, 0.04, 0.03, 0.2]
    checks = [Check(name=str(i), kind="statistical", statistic=0.0, dof=1, p_value=p) for i, p in enumerate(ps)]
    holm(checks, alpha=0.05)
    # thresholds 0.05/4, 0.05/3, 0.05/2, 0.05: only the smallest p is rejected, then it stops
    assert [c.passed for c in checks] == [False, True, True, True]


def test_uniform_energy_law_is_exact():
    """The 1-D formula against a fine quadrature, and its density peaks at the saddle c²/(2I₂)."""
    inertia, c = (1.0, 2.0, 3.0), 1.3
    h = fp.rigid_body(inertia)
    pts, w = fp.sphere_quadrature(n=1500, radius=c)
    hv = h.value(pts)
    E = np.array([0.12, 0.2, 0.3, 0.42, 0.6, 0.8])
    ref = np.array([np.sum(w[hv < e]) for e in E]) / (4 * math.pi * c * c)
    got = rigid_body_uniform_energy_cdf(E, inertia, c)
    assert np.max(np.abs(got - ref)) < 2e-3  # the node-count reference itself is O(1/n) accurate
    grid = np.linspace(c * c / 6 + 1e-4, c * c / 2 - 1e-4, 2001)
    cdf = rigid_body_uniform_energy_cdf(grid, inertia, c)
    assert np.all(np.diff(cdf) >= -1e-12) and cdf[0] < 1e-3 and cdf[-1] > 1 - 1e-3
    dens = np.gradient(cdf, grid)
    assert abs(grid[np.argmax(dens)] - c * c / 4) < 5e-3


@pytest.fixture(scope="module")
def paper_time_averages():
    """The paper's case, quick size: 32768 particles, Strang dt = 0.1, averages over t ∈ [35, 60]."""
    m = _paper()
    feats = moment_features(4)
    bins = BinGrid(24)
    r = fp.sample(m, particles=32768, dt=0.1, t_end=60.0, seed=mc_seed(1), scheme="strang", record_every=10,
                  accumulators=[lambda: TimeAverage(feats, t_start=35.0), lambda: TimeAverage(bins.one_hot, t_start=35.0)])
    return m, bins, r


def _reference_density(h, beta, name, bins, lmax=48):
    """An arbitrary Gibbs-type reference exp(-β h)/Z, projected on the basis."""
    m = _paper()
    p = fp.FokkerPlanckProblem(m, lmax=lmax)
    g = fp.GibbsDensity.build(hamiltonian=h, beta=beta, radius=1.0)
    return Reference(name=name, x=p.basis.analysis(g(p.basis.points)), lmax=lmax, radius=1.0, hamiltonian=m.hamiltonian, degree=4, bins=bins)


def _verdict(ref, bins, r, m):
    mom, occ = r.accumulators
    checks = compare_time_averages(mom, occ, ref, degree=4, label="mc")
    checks.append(ks_energy("ks", m.hamiltonian.value(r.final), ref.energy, seed=1))
    holm(checks, alpha=0.01)
    return all(c.passed for c in checks), checks


def test_validation_accepts_the_right_model(paper_time_averages):
    m, bins, r = paper_time_averages
    ok, checks = _verdict(_reference_density(m.hamiltonian, 4.0, "right", bins), bins, r, m)
    assert ok, [(c.name, c.p_value) for c in checks]


@pytest.mark.parametrize(
    "wrong",
    ["beta off by 5%", "misprinted dissipation sign", "missing factor 1/2 on the noise"],
)
def test_validation_rejects_wrong_models(paper_time_averages, wrong):
    """Power: at the quick sample size the validation FAILS against each classic mistake.

    β off by 5 % (θ = 0.525); the printed sign +θΠ×(Π×∇h) has invariant law exp(+βh);
    without the ½ of the generator the law is exp(-θh/σ²), i.e. β/2.
    """
    m, bins, r = paper_time_averages
    A = np.diag([1.0, 0.5, 1 / 3])
    refs = {
        "beta off by 5%": (m.hamiltonian, 4.2),
        "misprinted dissipation sign": (fp.QuadraticHamiltonian(matrix=-A), 4.0),
        "missing factor 1/2 on the noise": (m.hamiltonian, 2.0),
    }
    h, beta = refs[wrong]
    ok, checks = _verdict(_reference_density(h, beta, wrong, bins), bins, r, m)
    assert not ok
    assert min(c.p_value for c in checks) < 1e-6


def test_every_case_passes_in_quick_mode(tmp_path):
    """All cases in quick mode as ONE report: one Holm family over all their statistical
    checks, so the false-alarm rate of this test is FAMILY_ALPHA (not ~1 - (1 - α)^15).
    Seeds: FOKKER_PLANCK_SEED (or each case's own seed) + the case's index."""
    cases = []
    for i, path in enumerate(CASES):
        case = load_case(path)
        cases.append(apply_overrides(case, {("monte-carlo", "seed"): mc_seed(case["monte-carlo"]["seed"]) + i}))
    report = validate_cases(cases, out=tmp_path, mode="quick", figures=False)
    failing = [(r["case"], c["name"], c["statistic"], c["p_value"], c["extra"].get("holm_threshold", c["tolerance"]))
               for r in report["cases"] for c in r["checks"] if c["kind"] != "claim" and not c["passed"]]
    assert report["passed"], failing
    for r in report["cases"]:
        own = [c for c in r["checks"] if c["kind"] != "claim"]
        assert len(own) >= 2, r["case"]
        assert all(c["p_value"] is None or 0 <= c["p_value"] <= 1 for c in r["checks"])
        assert r["info"]["seed"] == r["parameters"]["monte-carlo"]["seed"]
    n_stat = sum(c["kind"] == "statistical" for r in report["cases"] for c in r["checks"])
    assert all(r["multiple_testing"] == f"Holm over the {n_stat} statistical checks of the report" for r in report["cases"])


def _tiny_case(folder: Path, sigma: float):
    folder.mkdir()
    path = folder / "case.toml"
    path.write_text(f"""[system]
kind = "rigid-body"
[noise]
sigma = {sigma}
[dissipation]
theta = 0.5
[solver]
lmax = 12
[monte-carlo]
particles = 4096
dt = 0.1
t_end = 4.0
burn_in = 2.0
[validation]
kind = "invariant"
degree = 2
""")
    return load_case(path)


def test_cases_of_the_same_file_name_keep_their_own_figures(tmp_path):
    """a/case.toml and b/case.toml in one report: distinct figure files, each embedded in its own section."""
    cases = [_tiny_case(tmp_path / "a", 0.5), _tiny_case(tmp_path / "b", 1.0)]
    assert cases[0].name == cases[1].name == "case"
    out = tmp_path / "report"
    report = validate_cases(cases, out=out, mode="quick")
    tags = [r["tag"] for r in report["cases"]]
    assert tags == ["case", "case-2"]
    text = (out / "report.html").read_text()
    sections = text.split("<h2>case: ")[1:]
    assert len(sections) == 2
    for r, section in zip(report["cases"], sections):
        assert r["figures"] and all(f.startswith(r["tag"] + "-") for f in r["figures"].values())
        for fname in r["figures"].values():
            data = __import__("base64").b64encode((out / fname).read_bytes()).decode()
            assert data in section
    assert (out / "case-density.png").read_bytes() != (out / "case-2-density.png").read_bytes()


def test_figure_tags_are_unique():
    from fokker_planck.validation import figure_tags

    assert figure_tags(["a", "b", "a", "a"]) == ["a", "b", "a-2", "a-3"]
    assert figure_tags(["a", "a-2", "a"]) == ["a", "a-2", "a-3"]


def test_saddle_window_check_has_power_where_ks_has_little():
    """Exact uniform samples pass the window test at the saddle energy; energies blurred by
    the window half-width w (the log spike smeared out) fail it, while KS barely notices."""
    from fokker_planck.sampling.sde import uniform_on_sphere
    from fokker_planck.validation import SADDLE_WINDOW, _energy_law_checks

    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.0))
    rng = np.random.default_rng(mc_seed(21))
    h = m.hamiltonian.value(uniform_on_sphere(rng, 100000))
    ks, window = _energy_law_checks(m, h, 1)
    assert window.kind == ks.kind == "statistical" and window.dof == 3 and ks.dof is None
    assert window.p_value > 1e-3 and ks.p_value > 1e-3
    w = SADDLE_WINDOW * (1 - 1 / 3) / 2
    _, blurred = _energy_law_checks(m, h + w * rng.standard_normal(h.size), 1)
    assert blurred.p_value < 1e-6


def _synthetic_heavy_top(limit, *, n=16384, seed=22):
    """Snapshots with <Γ₃>(t) = limit - 0.68/<|Π|²>(t), <|Π|²> = 3.8 + 0.073 t (what the θ = 0 top shows),
    per-particle noise 0.55 correlated across times (a shared component)."""
    rng = np.random.default_rng(mc_seed(seed))
    times = [15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 80.0, 120.0, 160.0, 200.0]
    shared = rng.standard_normal(n)
    snaps = {}
    for t in times:
        P2 = 3.8 + 0.073 * t
        X = np.zeros((n, 6))
        X[:, 0] = math.sqrt(P2)
        X[:, 5] = limit - 0.68 / P2 + 0.55 * (0.3 * shared + math.sqrt(1 - 0.09) * rng.standard_normal(n))
        snaps[t] = X
    return snaps


def test_uniform_limit_claim_tests_the_limit_not_a_window():
    """<Γ₃> still at -0.1 at t = 40 but tending to 0: the claim holds; tending to -0.05: refuted."""
    from fokker_planck.validation import _uniform_limit_claim

    holds, trend = _uniform_limit_claim(_synthetic_heavy_top(0.0), t_start=15.0)
    assert holds.kind == "claim" and holds.p_value > 1e-3 and trend["mean_gamma3"][0] < -0.1
    assert holds.extra["gof_p"] > 1e-3
    refuted, _ = _uniform_limit_claim(_synthetic_heavy_top(-0.05), t_start=15.0)
    assert refuted.p_value < 1e-4 and abs(refuted.extra["limit"] + 0.05) < 4 * refuted.extra["limit_se"]
    # from a short window (t <= 40) the limit is not determined: the claim is not refuted
    short = {t: X for t, X in _synthetic_heavy_top(-0.05).items() if t <= 40}
    undecided, _ = _uniform_limit_claim(short, t_start=15.0)
    assert undecided.p_value > 1e-3 and undecided.extra["limit_se"] > 0.05


def test_report_files(tmp_path):
    case = load_case(CASES[[p.stem for p in CASES].index("paper-rigid-body")])
    report = validate_cases([case], out=tmp_path, mode="quick")
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["passed"] == report["passed"]
    text = (tmp_path / "report.html").read_text()
    assert "data:image/png;base64" in text and "git_revision" in text
    for c in data["cases"][0]["checks"]:
        assert html.escape(c["name"]) in text
    assert (tmp_path / "paper-rigid-body-density.png").stat().st_size > 1000
    info = data["cases"][0]["info"]
    assert info["seed"] == 1 and info["particles"] > 0
    assert data["provenance"]["numpy"] == np.__version__


class _ItoMisread(fp.Model):
    """The model a user gets by reading the noise as Itô and projecting back on the sphere.

    Itô noise Π × σ_i dW_i equals the Stratonovich noise plus the drift -½ Σ_i (Π × σ_i) × σ_i
    = -½ (SΠ - tr(S) Π); on the sphere its tangential part -½ (SΠ)_⊥ = ω_extra × Π remains,
    ω_extra = -Π × SΠ / (2c²).  It vanishes for isotropic noise, not for anisotropic noise.
    """

    def omega(self, Pi):
        Pi = np.asarray(Pi, dtype=float)
        return super().omega(Pi) - np.cross(Pi, Pi @ self.noise.covariance) / (2 * self.radius**2)

    def omega_polynomial(self):
        w0, W1, W2 = super().omega_polynomial()
        eps = LEVI_CIVITA
        return w0, W1, W2 - np.einsum("jab,bd->jad", eps, self.noise.covariance) / (2 * self.radius**2)


def test_validation_rejects_ito_noise_read_as_stratonovich():
    vectors = fp.Noise(vectors=[[0.8, 0.0, 0.0], [0.0, 0.4, 0.3]])
    right = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=vectors, dissipation=fp.Dissipation(1.0, "noise-matched"))
    wrong = _ItoMisread(hamiltonian=right.hamiltonian, noise=vectors, dissipation=right.dissipation)
    x = np.array([[0.3, -0.5, 0.8]]) / np.linalg.norm([0.3, -0.5, 0.8])
    assert np.max(np.abs(np.cross(wrong.omega(x) - right.omega(x), x))) > 0.01  # the drifts differ on the sphere
    feats = moment_features(4)
    bins = BinGrid(24)
    r = fp.sample(right, particles=32768, dt=0.1, t_end=70.0, seed=mc_seed(2), scheme="strang", record_every=10,
                  accumulators=[lambda: TimeAverage(feats, t_start=50.0), lambda: TimeAverage(bins.one_hot, t_start=50.0)])
    verdicts = {}
    for name, model in (("right", right), ("ito", wrong)):
        p = fp.FokkerPlanckProblem(model, lmax=32)
        ref = Reference(name=name, x=p.steady_state().coefficients, lmax=32, radius=1.0, hamiltonian=right.hamiltonian, degree=4, bins=bins)
        verdicts[name] = _verdict(ref, bins, r, right)
    assert verdicts["right"][0], [(c.name, c.p_value) for c in verdicts["right"][1]]
    assert not verdicts["ito"][0] and min(c.p_value for c in verdicts["ito"][1]) < 1e-6


def test_report_wide_holm_makes_one_family():
    """All statistical checks of a report form one family; claims are a family of their own."""
    from fokker_planck.validation import _report_wide_holm

    def case(ps, claims=()):
        checks = [Check(name=f"s{i}", kind="statistical", statistic=0.0, dof=1, p_value=p).as_dict() for i, p in enumerate(ps)]
        checks += [Check(name=f"c{i}", kind="claim", statistic=0.0, dof=1, p_value=p).as_dict() for i, p in enumerate(claims)]
        checks.append(Check(name="d", kind="deterministic", statistic=0.0, dof=None, p_value=None, passed=True).as_dict())
        return {"checks": checks, "passed": None}

    results = [case([0.5] * 9 + [7e-4]), case([0.3] * 10, claims=[1e-30])]
    _report_wide_holm(results)
    # 20 statistical checks: the smallest p is compared with 0.01/20 = 5e-4 and survives;
    # within its own case (10 checks, 0.01/10 = 1e-3) it would have failed
    assert results[0]["passed"] and results[1]["passed"]
    assert results[0]["checks"][9]["extra"]["holm_threshold"] == pytest.approx(0.01 / 20)
    claim = results[1]["checks"][10]
    assert claim["kind"] == "claim" and not claim["passed"] and claim["extra"]["holm_threshold"] == pytest.approx(0.01)
    results = [case([0.5] * 9 + [1e-5]), case([0.3] * 10)]
    _report_wide_holm(results)
    assert not results[0]["passed"] and results[1]["passed"]
    per_case = [Check(**d) for d in case([0.5] * 9 + [7e-4])["checks"]]
    holm(per_case, alpha=0.01)
    assert not per_case[9].passed  # the same p-value in a family of ten is rejected


def test_a_claim_whose_trend_model_does_not_fit_is_undetermined():
    """The full run (100,000 particles to t = 200) has a trend the model a + b u + c u² does not
    fit (p = 0.001): the claim was reported "holds" on the strength of an extrapolation the
    report itself called untrusted.  A law with <Γ₃> = -0.3 exp(-t/30) (no 1/<|Π|²> trend)
    makes the fit fail: the verdict is UNDETERMINED, neither holds nor refuted."""
    from fokker_planck.validation import _uniform_limit_claim, claim_verdict

    snaps = _synthetic_heavy_top(0.0, n=65536)
    for t, X in snaps.items():
        X[:, 5] += 0.68 / (3.8 + 0.073 * t) - 0.3 * math.exp(-t / 30.0)
    claim, _ = _uniform_limit_claim(snaps, t_start=15.0)
    assert claim.extra["gof_p"] <= 0.01 and claim.extra["undetermined"]
    assert claim_verdict(claim.as_dict() | {"passed": True}) == "UNDETERMINED"
    good, _ = _uniform_limit_claim(_synthetic_heavy_top(0.0), t_start=15.0)
    assert claim_verdict(good.as_dict() | {"passed": True}) == "holds"


def test_validation_fails_on_an_unconverged_solver(tmp_path):
    """anisotropic-casimir at lmax 4 (no exact law to compare with): the steady state is not
    converged (truncation error 0.03), yet the report said PASS."""
    case = apply_overrides(load_case(CASES[[p.stem for p in CASES].index("anisotropic-casimir")]), {("solver", "lmax"): 4, ("monte-carlo", "particles"): 4096})
    report = validate_cases([case], out=tmp_path, mode="quick")
    checks = {c["name"]: c for c in report["cases"][0]["checks"]}
    assert not checks["solver steady state converged (residual, resolution, truncation error, conditioning)"]["passed"]
    assert not report["passed"]
