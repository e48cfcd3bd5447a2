"""Benchmark of the SO(4) rigid body's sampler kernels (fokker_planck.sampling.kernels.so4), one core.

* Throughput (particle-steps/s) of Lie–Trotter and Strang through ``fp.sample`` (one worker),
  best of 3 with the schemes' repeats interleaved, for isotropic noise (k = 6 noise vectors)
  and for three anisotropic vectors; target ≥ 10 M particle-steps/s for Lie–Trotter (issue 9).
* The radii |Π₊|, |Π₋| over 10⁶ steps (8 particles, dt = 0.01): largest relative drift.
* Weak orders: the bias of the stationary ⟨h⟩ and ⟨n₊·n₋⟩ (time averages over particles,
  standard errors across particles) against the exact Gibbs values (product Gauss quadrature,
  β = model.gibbs_beta = 8), at several dt; slope of log|bias| against log dt by weighted
  least squares with its standard error, and the constant bias/dt^p.

Prints its figures and writes them, with the machine, versions and load average, to
validation/results/benchmarks-so4-sampler.json.  Run (about 3 minutes on an idle core):
    .venv/bin/python validation/bench_so4_sampler.py [--skip-weak-order]
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # measure this checkout's package, not whichever one is installed

import fokker_planck as fp  # noqa: E402
from fokker_planck.sampling.kernels import so4 as K  # noqa: E402
from fokker_planck.io.files import write_json  # noqa: E402
from fokker_planck.systems.model import Dissipation  # noqa: E402
from fokker_planck.io.provenance import provenance  # noqa: E402
from fokker_planck.systems.so4 import SO4Model, SO4Noise, so4_rigid_body  # noqa: E402
from tests.test_so4_sampler import (  # noqa: E402  (the tests' exact values and driver)
    LAMBDA, RADII, features, fitted_order, gibbs_expectation, gibbs_model, time_averages, uniform_states,
)

OUT = ROOT / "validation" / "results" / "benchmarks-so4-sampler.json"
SCHEMES = ("lie-trotter", "strang")
TARGET_LIE_TROTTER = 10.0  # M particle-steps/s
WEAK_DTS = {"lie_trotter": [0.4, 0.2, 0.1, 0.05], "strang": [0.8, 0.565685, 0.4, 0.282843]}
ORDERS = {"lie_trotter": 1, "strang": 2}


def throughput(model, particles=2**18, steps=50, dt=0.05, repeats=3) -> dict:
    """Best of ``repeats`` throughputs (M particle-steps/s) of each scheme, repeats interleaved."""
    for s in SCHEMES:
        fp.sample(model, particles=64, dt=dt, t_end=dt, seed=0, scheme=s)  # compile / load the cache
    best = dict.fromkeys(SCHEMES, 0.0)
    for k in range(repeats):
        for s in SCHEMES:
            r = fp.sample(model, particles=particles, dt=dt, t_end=steps * dt, seed=k, scheme=s, keep_final=False)
            best[s] = max(best[s], r.particle_steps_per_s / 1e6)
    return {**best, "strang_over_lie_trotter": best["strang"] / best["lie-trotter"], "particles": particles, "steps": steps,
            "noise_vectors": int(model.noise.vectors.shape[0])}


def radius_drift(steps=10**6) -> dict:
    noise = SO4Noise(vectors=[[0.8, 0, 0, 0, 0.3, 0], [0, 0.4, 0, 0, 0, 0.5], [0.3, 0, 0.2, 0.3, 0, 0]])
    m = SO4Model(hamiltonian=so4_rigid_body(LAMBDA), noise=noise, dissipation=Dissipation(0.5), radii=(1.7, 0.6))
    out = {}
    for s in ("lie_trotter", "strang"):
        Y = uniform_states(np.random.default_rng(0), 8, m.radii)
        t = time.perf_counter()
        getattr(K, f"so4_{s}")(Y, steps, 0.01, *K.so4_kernel_args(m), np.random.Generator(np.random.SFC64(1)))
        rp, rm = m.casimirs(Y)
        out[s] = {"steps": steps, "max_relative_radius_drift": float(max(np.max(np.abs(rp / 1.7 - 1)), np.max(np.abs(rm / 0.6 - 1)))),
                  "wall_s": time.perf_counter() - t}
    return out


def weak_orders(particles=2**17, t_avg=40.0, seed=31) -> dict:
    m = gibbs_model()
    f5 = features(m)
    f = lambda Y: f5(Y)[:, 6:]  # noqa: E731  (n₊·n₋, h)
    exact = gibbs_expectation(m, m.gibbs_beta, f)
    uniform = gibbs_expectation(m, 0.0, f)
    Y0 = uniform_states(np.random.default_rng(seed), particles, RADII)
    res = {"model": m.describe(), "beta": m.gibbs_beta, "exact": {"n_plus.n_minus": exact[0], "h": exact[1]},
           "uniform_law_values": {"n_plus.n_minus": uniform[0], "h": uniform[1]}, "particles": particles, "t_burn": 10.0, "t_avg": t_avg}
    for s, dts in WEAK_DTS.items():
        rows = []
        for dt in dts:
            t = time.perf_counter()
            mu, se = time_averages(m, s, dt=dt, Y0=Y0, t_burn=10.0, t_avg=t_avg, seed=seed, feats=f, every=max(1, round(0.1 / dt)))
            rows.append({"dt": dt, "bias": (mu - exact).tolist(), "standard_error": se.tolist(), "wall_s": time.perf_counter() - t})
            print(f"  {s} dt = {dt:g}: bias (n+.n-, h) = {rows[-1]['bias']}, s.e. {se.tolist()}", flush=True)
        fits = {}
        for c, name in enumerate(("n_plus.n_minus", "h")):
            b = np.array([r["bias"][c] for r in rows])
            e = np.array([r["standard_error"][c] for r in rows])
            slope, slope_se = fitted_order(dts, b, e)
            p = ORDERS[s]
            fits[name] = {"slope": slope, "slope_standard_error": slope_se, "declared_order": p,
                          "bias_over_se": (b / e).tolist(), "constant_bias_over_dt_p": (b / np.array(dts) ** p).tolist()}
        res[s] = {"rows": rows, "fits": fits}
    return res


def main(*, weak: bool = True) -> dict:
    res: dict = {"provenance": provenance(), "package": str(Path(fp.__file__).parent), "load_average_at_start": os.getloadavg()}
    iso = gibbs_model()
    aniso = SO4Model(hamiltonian=so4_rigid_body(LAMBDA), noise=SO4Noise(vectors=[[0.8, 0, 0, 0, 0.3, 0], [0, 0.4, 0, 0, 0, 0.5], [0.3, 0, 0.2, 0.3, 0, 0]]),
                     dissipation=Dissipation(0.5, "noise-matched"), radii=RADII)
    res["isotropic_M_per_s"] = throughput(iso)
    res["three_vectors_M_per_s"] = throughput(aniso)
    res["targets"] = {"lie_trotter_M_per_s": TARGET_LIE_TROTTER}
    res["radii_over_1e6_steps"] = radius_drift()
    if weak:
        res["weak_order"] = weak_orders()
    res["load_average_at_end"] = os.getloadavg()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_json(OUT, res)
    return res


if __name__ == "__main__":
    r = main(weak="--skip-weak-order" not in sys.argv)
    print(f"package {r['package']}")
    print(f"load average (1, 5, 15 min) at start {r['load_average_at_start']}, at end {r['load_average_at_end']}")
    for key, name in (("isotropic_M_per_s", "isotropic noise (6 vectors)"), ("three_vectors_M_per_s", "3 noise vectors, noise-matched")):
        v = r[key]
        print(f"{name}, {v['particles']} particles x {v['steps']} steps: lie-trotter {v['lie-trotter']:.1f}, strang {v['strang']:.1f} "
              f"M particle-steps/s (target lie-trotter >= {TARGET_LIE_TROTTER:g}); strang / lie-trotter = {v['strang_over_lie_trotter']:.2f}")
    for s, v in r["radii_over_1e6_steps"].items():
        print(f"radii over {v['steps']} steps, {s}: max relative drift {v['max_relative_radius_drift']:.1e}")
    if "weak_order" in r:
        for s in ORDERS:
            for name, fit in r["weak_order"][s]["fits"].items():
                print(f"weak order {s} from <{name}>: slope {fit['slope']:.3f} +- {fit['slope_standard_error']:.3f} (declared {fit['declared_order']}); "
                      f"bias/s.e. {np.round(fit['bias_over_se'], 1).tolist()}; bias/dt^p {np.round(fit['constant_bias_over_dt_p'], 5).tolist()}")
    print(f"wrote {OUT}")
