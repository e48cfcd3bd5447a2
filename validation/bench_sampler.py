"""Benchmark of the Monte Carlo sampler (one core: the kernels are serial, one worker).

Prints its figures and writes them, with the machine and versions, to
validation/results/benchmarks-sampler.json.  Run:  .venv/bin/python validation/bench_sampler.py [--skip-paper-run]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import fokker_planck as fp
from fokker_planck.files import write_json
from fokker_planck.provenance import provenance

OUT = Path(__file__).resolve().parent / "results" / "benchmarks-sampler.json"


def rate(system, scheme, particles, steps, dt, repeats=3):
    fp.sample(system, particles=64, dt=dt, t_end=dt, seed=0, scheme=scheme)  # compile / load the cache
    best = None
    for k in range(repeats):
        r = fp.sample(system, particles=particles, dt=dt, t_end=steps * dt, seed=k, scheme=scheme, keep_final=False)
        best = r.particle_steps_per_s if best is None else max(best, r.particle_steps_per_s)
    return best


def main(paper_run: bool = True) -> dict:
    res: dict = {"provenance": provenance(), "reference_points_M_per_s": {"torchsde (Stratonovich Heun, batched)": 2.7, "sdeint": 0.012, "paper odeint split": 0.0036}}
    rb = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))
    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], mg=1.0, sigma=0.5 * np.eye(3), theta=0.2)
    res["rigid_body_M_per_s"] = {s: rate(rb, s, 10**6, 100, 0.1) / 1e6 for s in ("lie-trotter", "strang")}
    res["heavy_top_M_per_s"] = {s: rate(ht, s, 10**6, 50, 0.01) / 1e6 for s in ("lie-trotter", "strang")}
    res["targets_M_per_s"] = {"rigid_body_lie_trotter": 30.0, "heavy_top": 15.0}
    if paper_run:
        t = time.perf_counter()
        r = fp.sample(rb, particles=400_000, dt=0.01, t_end=100.0, seed=1, scheme="lie-trotter")
        wall = time.perf_counter() - t
        res["paper_run"] = {"particles": 400_000, "steps": r.steps, "dt": r.dt, "scheme": r.scheme, "wall_s": wall, "target_s": 180.0,
                            "max_orbit_drift": float(np.max(np.abs(np.linalg.norm(r.final, axis=1) - 1.0)))}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_json(OUT, res)
    return res


if __name__ == "__main__":
    r = main(paper_run="--skip-paper-run" not in sys.argv)
    for k, v in r["rigid_body_M_per_s"].items():
        print(f"rigid body, {k}: {v:.1f} M particle-steps/s (10^6 particles; target 30 for lie-trotter; torchsde 2.7)")
    for k, v in r["heavy_top_M_per_s"].items():
        print(f"heavy top, {k}: {v:.1f} M particle-steps/s (target 15)")
    if "paper_run" in r:
        p = r["paper_run"]
        print(f"paper run, 4e5 particles x {p['steps']} steps ({p['scheme']}): {p['wall_s']:.1f} s (target 180 s); max | |Pi| - 1 | = {p['max_orbit_drift']:.1e}")
    print(f"wrote {OUT}")
