"""The sampler refuses what it cannot do right (issue 8, item 9 and the sampler's part of "Files").

* a step beyond the drift's stability/accuracy limit (θ = 1000 at dt = 0.1 put the mass on
  the wrong axis) is refused with a step that works, and that step gives the Gibbs law;
* rates that overflow (huge mg, tiny inertia: all-NaN samples before) are refused, and a
  state that turns non-finite during a run is a SolverError naming the step;
* huge sizes are refused before anything is allocated, naming the memory or time;
* Ctrl-C inside one long compiled stream is honoured within a second, and the chunked
  stepping that makes it possible changes no bit of the result;
* von Mises–Fisher starts stay exact for κ → 0 and κ = 10⁶.
"""

from __future__ import annotations

import glob
import math
import os
import re
import subprocess
import time

import numpy as np
import pytest
from scipy import stats

import fokker_planck as fp
from fokker_planck.sampling import sde
from fokker_planck.sampling.kernels import rotations as K
from fokker_planck.io.cases import load_case

from .conftest import mc_seed

ALPHA = 1e-4
Z_CRIT = stats.norm.isf(ALPHA / 2)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _stiff(theta=1000.0):
    return fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta))


def _paper():
    return _stiff(0.5)


# -- 1. the drift step -------------------------------------------------------------------
@pytest.mark.parametrize("scheme", sorted(fp.SDE_SCHEMES))
def test_stiff_dissipation_is_refused_naming_the_rate_and_a_step_that_works(scheme):
    """θ = 1000, c = 1, I = (1, 2, 3): λ = θc²(1 - 1/3) = 666.7; dt = 0.1 is λdt = 67."""
    limit = fp.get_sde_scheme(scheme).max_relaxation_step
    with pytest.raises(fp.InvalidParameterError) as e:
        fp.sample(_stiff(), particles=10, dt=0.1, t_end=10.0, seed=1, scheme=scheme)
    msg = str(e.value)
    assert "dt = 0.1 " in msg and "dissipation rate" in msg and "666.7" in msg, msg
    assert f"dt <= {limit / (1000 * 2 / 3):.3g}" in msg, msg
    suggested = float(re.search(r"use e\.g\. dt = ([0-9.e+-]+)", msg).group(1))
    assert suggested <= limit / (1000 * 2 / 3)
    fp.sample(_stiff(), particles=10, dt=suggested, t_end=10 * suggested, seed=1, scheme=scheme)  # accepted


def test_at_the_suggested_step_the_mass_sits_on_the_right_axis():
    """At the step the refusal suggests, the final states agree with the Gibbs law β = 8000
    (mass at ±e₃, the minimum of h) within the CLT error of 4096 particles; at dt = 0.1 the
    same run (before the refusal) had ⟨Π₃²⟩ = 0.28 against 0.999."""
    m = _stiff()
    t_end = 0.2  # 33 relaxation times 1/(θc²(1/2 - 1/3)) of the slowest direction
    with pytest.raises(fp.InvalidParameterError) as e:
        fp.sample(m, particles=4096, dt=0.1, t_end=t_end, seed=1, scheme="strang")
    dt = float(re.search(r"use e\.g\. dt = ([0-9.e+-]+)", str(e.value)).group(1))
    r = fp.sample(m, particles=4096, dt=dt, t_end=t_end, seed=mc_seed(31), scheme="strang")
    feats = lambda X: np.column_stack([1.0 - X[:, 2] ** 2, m.hamiltonian.value(X) - 1.0 / 6.0])  # noqa: E731
    exact = fp.exact_invariant_density(m).expectation(feats)
    F = feats(r.final)
    z = (F.mean(0) - exact) / (F.std(0) / math.sqrt(len(F)))
    assert np.all(np.abs(z) < Z_CRIT), (F.mean(0), exact, z)


def test_validation_cases_are_accepted_at_their_steps():
    """Every shipped case, in its default, quick and full modes, is inside the drift limits."""
    files = sorted(glob.glob(os.path.join(ROOT, "validation", "cases", "*.toml")))
    assert len(files) >= 15
    for f in files:
        base = load_case(f)
        for case in (base, base.with_mode("quick"), base.with_mode("full")):
            mc = case["monte-carlo"]
            scheme = fp.get_sde_scheme(mc["scheme"])
            rates = sde.drift_rates(case.system)
            rates.check(mc["dt"], scheme, 1.0)
            assert mc["dt"] <= 0.5 * rates.max_dt(scheme), (f, mc["dt"], rates)  # with a margin of 2


def test_drift_rates_of_the_paper_body():
    """Casimir form: λ = θc²·(a_max - a_min); noise-matched: θ|S| in place of θ; precession c|A| + |b|."""
    r = sde.drift_rates(fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5), radius=2.0))
    assert r.relaxation == pytest.approx(0.5 * 4 * (1 - 1 / 3)) and r.precession == pytest.approx(2.0)
    nm = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([1, 0.5, 0.25]), field=[0, 0, 3]), noise=fp.Noise(vectors=[[0.8, 0, 0], [0, 0.4, 0.3]]),
                  dissipation=fp.Dissipation(1.0, "noise-matched"))
    r = sde.drift_rates(nm)
    assert r.relaxation == pytest.approx(0.64 * (0.75 + 3.0)) and r.precession == pytest.approx(1.0 + 3.0)


# -- 2. overflowing rates and non-finite states ---------------------------------------------
@pytest.mark.parametrize(
    "system",
    [
        fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], mg=1e200, sigma=0.5 * np.eye(3)),
        fp.HeavyTop(inertia=[1e-300, 1, 1], chi=[0, 0, 1], sigma=0.5 * np.eye(3)),
        fp.Model(hamiltonian=fp.rigid_body([1e-300, 1, 1]), noise=fp.Noise.isotropic(0.5)),
    ],
    ids=["mg 1e200", "heavy top inertia 1e-300", "rigid body inertia 1e-300"],
)
def test_rates_beyond_double_precision_are_refused(system):
    """These wrote all-NaN samples with no error before."""
    with pytest.raises(fp.InvalidParameterError, match=r"dt = 0\.01 is too large for the precession rate .* out of reach"):
        fp.sample(system, particles=100, dt=0.01, t_end=1.0, seed=1)


def test_a_rate_that_overflows_is_refused():
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(1e300), radius=1e10)
    with pytest.raises(fp.InvalidParameterError, match="dissipation rate .* is inf in double precision"):
        fp.sample(m, particles=10, dt=0.01, t_end=1.0, seed=1)


def test_heavy_top_rates_scale_with_the_initial_momentum():
    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], sigma=0.5 * np.eye(3))
    X0 = np.tile([1e6, 0, 0, 1.0, 0, 0], (4, 1))
    with pytest.raises(fp.InvalidParameterError, match="precession rate"):
        fp.sample(ht, particles=4, dt=0.01, t_end=1.0, seed=1, initial=X0)
    with pytest.raises(fp.InvalidParameterError, match="precession rate"):
        fp.sample(ht, particles=4, dt=0.01, t_end=1.0, seed=1, initial=lambda rng, n: X0[:n])


def test_a_state_that_turns_non_finite_is_a_solver_error(monkeypatch):
    """The driver checks every chunk; a state that overflows names the particle and the step."""

    real_kernel = K.so3_lie_trotter

    def bad_kernel(P, nsteps, dt, *args):
        real_kernel(P, nsteps, dt, *args)
        bad_kernel.steps += nsteps
        if bad_kernel.steps >= 37:
            P[5, 1] = np.inf

    bad_kernel.steps = 0
    monkeypatch.setattr(K, "so3_lie_trotter", bad_kernel)  # the registry resolves kernels by name at run time
    monkeypatch.setattr(sde, "FIRST_CHUNK_PARTICLE_STEPS", 1)
    monkeypatch.setattr(sde, "CHUNK_SECONDS", 1e-12)  # one step per call
    with pytest.raises(fp.SolverError, match=r"particle 5 is not finite after step 37 \(t = 0\.37; finite after step 36\)"):
        fp.sample(_paper(), particles=10, dt=0.01, t_end=1.0, seed=1, scheme="lie-trotter")


# -- 3. huge sizes ---------------------------------------------------------------------------
def test_huge_sizes_are_refused_before_anything_is_allocated():
    m = _paper()
    t = time.perf_counter()
    with pytest.raises(fp.InvalidParameterError, match=r"particles = 1000000000000 would need 21.8 TiB .* memory available; expected at most \d+ particles"):
        fp.sample(m, particles=10**12, dt=0.1, t_end=1.0, seed=1)
    with pytest.raises(fp.InvalidParameterError, match=r"1000000000000 x 100 = 1e\+14 particle-steps would take about 3\.33e\+06 s"):
        fp.sample(m, particles=10**12, dt=0.1, t_end=10.0, seed=1, keep_final=False)
    with pytest.raises(fp.InvalidParameterError, match=r"t_end / dt = 1 / 1e-300 = 1e\+300 steps"):
        fp.sample(m, particles=10, dt=1e-300, t_end=1.0, seed=1)
    with pytest.raises(fp.InvalidParameterError, match=r"= inf steps"):
        fp.sample(m, particles=10, dt=1e-320, t_end=1e10, seed=1)
    with pytest.raises(fp.InvalidParameterError, match=r"record_every = 1 gives 1000000000 observations .* expected record_every >= 100"):
        fp.sample(m, particles=10, dt=1e-9, t_end=1.0, seed=1, accumulators=[lambda: fp.TimeAverage(lambda X: X)])
    with pytest.raises(fp.InvalidParameterError, match="is not a whole number of steps"):
        fp.sample(m, particles=10, dt=0.3, t_end=1.0, seed=1)
    assert time.perf_counter() - t < 1.0


# -- 4. chunks: Ctrl-C within a second, and not a bit changed ----------------------------------
@pytest.mark.parametrize("scheme", sorted(fp.SDE_SCHEMES))
@pytest.mark.parametrize("kind", ["rigid body", "heavy top"])
def test_chunked_steps_are_bitwise_one_call(monkeypatch, scheme, kind):
    """One step per compiled call gives the bits of one call over all steps, stream by stream."""
    system = _paper() if kind == "rigid body" else fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], sigma=0.5 * np.eye(3), eta=0.1 * np.eye(3), theta=0.2)
    n, dt, steps, seed = sde.STREAM_SIZE + 7, 0.05, 40, 11
    d, args = sde._kernel_args(system)
    sch = fp.get_sde_scheme(scheme)
    kernel = sch.kernel(system)
    expect = []
    for s, (lo, hi) in enumerate([(0, sde.STREAM_SIZE), (sde.STREAM_SIZE, n)]):
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(s,))))
        G = fp.uniform_on_sphere(rng, hi - lo)
        X = G.copy() if d == 3 else np.concatenate([G, G], axis=1)
        kernel(X, steps, dt, *args, rng)
        expect.append(X)
    expect = np.concatenate(expect)
    default = fp.sample(system, particles=n, dt=dt, t_end=steps * dt, seed=seed, scheme=scheme)
    monkeypatch.setattr(sde, "FIRST_CHUNK_PARTICLE_STEPS", 1)
    monkeypatch.setattr(sde, "CHUNK_SECONDS", 1e-12)
    acc = lambda: fp.TimeAverage(lambda X: X[:, :3])  # noqa: E731
    chunked = fp.sample(system, particles=n, dt=dt, t_end=steps * dt, seed=seed, scheme=scheme, accumulators=[acc], record_every=7, snapshot_times=[0.5])
    assert np.array_equal(default.final, expect)
    assert np.array_equal(chunked.final, expect)


def test_ctrl_c_inside_one_long_stream_returns_within_a_second():
    """One stream of ~10 s of compiled work: SIGINT after 0.3 s returns in under a second.

    The signal comes from another process, as a terminal's Ctrl-C does: a thread of this
    process could not even run while a compiled kernel holds the interpreter lock.
    """
    m = _paper()
    fp.sample(m, particles=8, dt=0.01, t_end=0.1, seed=1, scheme="strang")  # compiled / cache loaded
    delay = 0.3
    killer = subprocess.Popen(["/bin/sh", "-c", f"sleep {delay}; kill -INT {os.getpid()}"])
    t0 = time.perf_counter()
    try:
        r = fp.sample(m, particles=sde.STREAM_SIZE, dt=0.01, t_end=200.0, seed=1, scheme="strang")
    finally:
        killer.wait()
    elapsed = time.perf_counter() - t0
    assert killer.returncode == 0
    assert r.interrupted and r.particles_done == 0 and r.final.shape == (0, 3)
    assert elapsed < delay + 1.0, elapsed


# -- von Mises–Fisher starts -------------------------------------------------------------------
def test_von_mises_fisher_huge_kappa_is_exact():
    """κ = 10⁶: 1 - μ·n is exponential with mean 1/κ (the truncation at 2 is e^{-2κ} away)."""
    n, kappa, mu = 20_000, 1e6, np.array([0.0, 0.6, 0.8])
    X = fp.von_mises_fisher_sample(np.random.default_rng(mc_seed(41)), n, mean=mu, kappa=kappa, radius=2.0)
    assert np.all(np.isfinite(X)) and np.allclose(np.linalg.norm(X, axis=1), 2.0, rtol=1e-15, atol=0)
    y = kappa * (1.0 - X @ mu / 2.0)
    assert stats.kstest(y, "expon").pvalue > ALPHA


def test_von_mises_fisher_tiny_kappa_is_uniform():
    """κ = 1e-300 is the uniform law (w = μ·n uniform on [-1, 1]); it was a point mass at μ."""
    X = fp.von_mises_fisher_sample(np.random.default_rng(mc_seed(43)), 20_000, mean=[0, 0, 1], kappa=1e-300)
    assert stats.kstest(X[:, 2], "uniform", args=(-1, 2)).pvalue > ALPHA


def test_von_mises_fisher_end_point_is_finite():
    """u = 0 (probability 2⁻⁵³ per draw) with e^{-2κ} underflowing is the antipode, not -inf."""

    class ZeroFirst:
        def random(self, n):
            return np.r_[0.0, np.full(n - 1, 0.5)]

    X = fp.von_mises_fisher_sample(ZeroFirst(), 3, mean=[0, 0, 1], kappa=1e6)
    assert np.all(np.isfinite(X)) and X[0, 2] == -1.0


def test_von_mises_fisher_bad_parameters_are_refused():
    rng = np.random.default_rng(0)
    for kappa in (-1.0, math.nan, math.inf):
        with pytest.raises(fp.InvalidParameterError, match="kappa"):
            fp.von_mises_fisher_sample(rng, 3, mean=[0, 0, 1], kappa=kappa)
    with pytest.raises(fp.InvalidParameterError, match="mean"):
        fp.von_mises_fisher_sample(rng, 3, mean=[0, 0, 0], kappa=1.0)


@pytest.mark.parametrize("scheme", ["lie-trotter", "strang"])
def test_weak_noise_at_a_large_step_is_refused(scheme):
    """σ = 0.03 (Gibbs β = 4) at dt = 2: the precession limit alone let it through and the mass
    sat on the wrong axis (<Π₁²> = 0.56 against 0.24).  The drift's weak error must be small
    against the mixing rate σ² + λ; the suggested step is accepted."""
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.03), dissipation=fp.Dissipation(0.0018))
    with pytest.raises(fp.InvalidParameterError, match="too large for this noise") as exc:
        fp.sample(m, particles=64, dt=2.0, t_end=4.0, seed=1, scheme=scheme)
    dt = float(str(exc.value).split("use e.g. dt = ")[1].split()[0])
    fp.sample(m, particles=64, dt=dt, t_end=4.0, seed=1, scheme=scheme)


def test_heavy_top_whose_momentum_outgrows_the_step_is_stopped():
    """θ = 0: |Π| grows without bound, so a step accepted at t = 0 (dt·rate = 2) was used to
    t = 200 with dt·rate ≈ 18 and ⟨|Π|²⟩ = 52 against 18.7.  The rates are checked again
    between compiled calls."""
    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], mg=1.0, sigma=0.5 * np.eye(3), theta=0.0)
    with pytest.raises(fp.SolverError, match="momentum grew"):
        fp.sample(ht, particles=4096, dt=1.0, t_end=200.0, seed=1, scheme="strang")


def test_ctrl_c_with_worker_processes_is_prompt_and_keeps_finished_streams():
    """workers = 2: SIGINT used to return only when the run would have ended anyway, with
    nothing kept.  Workers now ignore SIGINT; the parent keeps the finished prefix and ends them."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    code = (
        "import fokker_planck as fp, json, time\n"
        "m = fp.Model(hamiltonian=fp.rigid_body([1,2,3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))\n"
        "fp.sample(m, particles=64, dt=0.1, t_end=0.2, seed=0, scheme='strang')\n"
        "print('ready', flush=True)\n"
        "r = fp.sample(m, particles=65536, dt=0.1, t_end=300.0, seed=1, scheme='strang', workers=2, block=1, keep_final=False,\n"
        "              progress=lambda done, total: print('batch', done, flush=True))\n"
        "print(json.dumps({'interrupted': r.interrupted, 'done': r.particles_done}), flush=True)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        assert p.stdout.readline().startswith("batch")  # a first batch is finished (however loaded the machine)
        t = time.perf_counter()
        os.killpg(p.pid, signal.SIGINT)
        line = p.stdout.readline()
        while line.startswith("batch"):  # batches that finished while the signal was on its way
            line = p.stdout.readline()
        out = json.loads(line)
        waited = time.perf_counter() - t
    finally:
        p.kill()
        p.wait()
    assert out["interrupted"] and out["done"] % 4096 == 0 and 0 < out["done"] < 65536, out
    assert waited < 2.0, waited


@pytest.mark.parametrize("t", [0.55, 0.04])
def test_snapshot_times_off_the_step_grid_are_refused(t):
    """0.55 at dt = 0.1 silently became 0.6; 0.04 was called 'outside (0, t_end]'."""
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5))
    with pytest.raises(fp.InvalidParameterError, match="not a whole number of steps"):
        fp.sample(m, particles=64, dt=0.1, t_end=2.0, seed=1, snapshot_times=[t])
