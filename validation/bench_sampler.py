"""Benchmark of the Monte Carlo sampler: the kernels' throughput on one core (workers=1), and the
paper run as a user gets it (the default: every usable core) against one worker.

Throughput of both schemes on the rigid body and the heavy top, best of 3 with the two
schemes' repeats interleaved (so that a change of the machine's load hits both), the
Strang / Lie–Trotter ratio of each system (issue 13: at least 0.6), and the paper's run
(4·10⁵ particles × 10⁴ steps, dt = 0.01) with Strang, the default of every validation
case (target 180 s); ``--lie-trotter-paper-run`` adds the same run with Lie–Trotter.
``--workers-only [STEPS]`` measures only the paper run's 4·10⁵ particles over STEPS steps (default
1000), the default workers against one worker alternately, three times each (issue 20: default
wall ≤ 0.6 × one worker's on 2 cores).

Prints its figures and writes them, with the machine, versions and load average, to
validation/results/benchmarks-sampler.json.  Run:
    .venv/bin/python validation/bench_sampler.py [--skip-paper-run] [--lie-trotter-paper-run]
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
from fokker_planck.io.files import write_json  # noqa: E402
from fokker_planck.io.provenance import provenance  # noqa: E402

OUT = ROOT / "validation" / "results" / "benchmarks-sampler.json"
SCHEMES = ("lie-trotter", "strang")
#: issue 13: Strang at >= this fraction of Lie–Trotter's throughput, and the paper's run within PAPER_RUN_TARGET_S
RATIO_TARGET = 0.6
PAPER_RUN_TARGET_S = 180.0


def rates(system, particles, steps, dt, repeats=3) -> dict:
    """Best of ``repeats`` throughputs (M particle-steps/s) of each scheme, repeats interleaved."""
    for s in SCHEMES:
        fp.sample(system, particles=64, dt=dt, t_end=dt, seed=0, scheme=s)  # compile / load the cache
    best = dict.fromkeys(SCHEMES, 0.0)
    for k in range(repeats):
        for s in SCHEMES:
            r = fp.sample(system, particles=particles, dt=dt, t_end=steps * dt, seed=k, scheme=s, keep_final=False, workers=1)
            best[s] = max(best[s], r.particle_steps_per_s / 1e6)
    return {**best, "strang_over_lie_trotter": best["strang"] / best["lie-trotter"]}


def paper_run(system, scheme: str) -> dict:
    t = time.perf_counter()
    r = fp.sample(system, particles=400_000, dt=0.01, t_end=100.0, seed=1, scheme=scheme)
    wall = time.perf_counter() - t
    return {"particles": 400_000, "steps": r.steps, "dt": r.dt, "scheme": r.scheme, "wall_s": wall, "target_s": PAPER_RUN_TARGET_S,
            "max_orbit_drift": float(np.max(np.abs(np.linalg.norm(r.final, axis=1) - 1.0)))}


def workers_ratio(system, steps: int = 1000, pairs: int = 3) -> dict:
    """The paper run's particles over ``steps`` steps: default workers against workers=1, alternately."""
    walls: dict = {"one": [], "default": []}
    used = None
    for k in range(pairs):
        for name, w in (("one", 1), ("default", None)):
            t = time.perf_counter()
            r = fp.sample(system, particles=400_000, dt=0.01, t_end=steps * 0.01, seed=1, keep_final=False, workers=w)
            walls[name].append(time.perf_counter() - t)
            used = r.workers if w is None else used
    ratio = min(walls["default"]) / min(walls["one"])
    return {"particles": 400_000, "steps": steps, "scheme": fp.schema.DEFAULT_SDE_SCHEME, "usable_cores": fp.resources.usable_cores(),
            "default_workers": used, "wall_s_one_worker": walls["one"], "wall_s_default": walls["default"],
            "best_default_over_best_one": ratio, "target": 0.6}


def main(*, paper: bool = True, lie_trotter_paper: bool = False) -> dict:
    res: dict = {"provenance": provenance(), "package": str(Path(fp.__file__).parent), "load_average_at_start": os.getloadavg(),
                 "reference_points_M_per_s": {"torchsde (Stratonovich Heun, batched)": 2.7, "sdeint": 0.012, "paper odeint split": 0.0036}}
    rb = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))
    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], mg=1.0, sigma=0.5 * np.eye(3), theta=0.2)
    res["rigid_body_M_per_s"] = rates(rb, 10**6, 100, 0.1)
    res["heavy_top_M_per_s"] = rates(ht, 10**6, 50, 0.01)
    res["targets"] = {"rigid_body_lie_trotter_M_per_s": 30.0, "heavy_top_M_per_s": 15.0, "strang_over_lie_trotter": RATIO_TARGET,
                      "paper_run_s": PAPER_RUN_TARGET_S}
    if paper:
        res["paper_run"] = paper_run(rb, "strang")
        if lie_trotter_paper:
            res["paper_run_lie_trotter"] = paper_run(rb, "lie-trotter")
    res["load_average_at_end"] = os.getloadavg()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_json(OUT, res)
    return res


if __name__ == "__main__":
    if "--workers-only" in sys.argv:
        rest = sys.argv[sys.argv.index("--workers-only") + 1:]
        rb = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))
        fp.sample(rb, particles=64, dt=0.01, t_end=0.01, seed=0)  # compile / load the cache
        w = {"provenance": provenance(), "load_average_at_start": os.getloadavg(), **workers_ratio(rb, int(rest[0]) if rest else 1000)}
        w["load_average_at_end"] = os.getloadavg()
        write_json(OUT.with_name("benchmarks-sampler-workers.json"), w)
        print(f"4e5 particles x {w['steps']} steps ({w['scheme']}): one worker {['%.1f' % x for x in w['wall_s_one_worker']]} s, "
              f"default ({w['default_workers']} workers of {w['usable_cores']} cores) {['%.1f' % x for x in w['wall_s_default']]} s; "
              f"best/best = {w['best_default_over_best_one']:.2f} (target <= 0.6); load {w['load_average_at_start']} -> {w['load_average_at_end']}")
        sys.exit(0)
    r = main(paper="--skip-paper-run" not in sys.argv, lie_trotter_paper="--lie-trotter-paper-run" in sys.argv)
    print(f"package {r['package']}")
    print(f"load average (1, 5, 15 min) at start {r['load_average_at_start']}, at end {r['load_average_at_end']}")
    for key, name in (("rigid_body_M_per_s", "rigid body (10^6 particles x 100 steps)"), ("heavy_top_M_per_s", "heavy top (10^6 particles x 50 steps)")):
        v = r[key]
        print(f"{name}: lie-trotter {v['lie-trotter']:.1f}, strang {v['strang']:.1f} M particle-steps/s; "
              f"strang / lie-trotter = {v['strang_over_lie_trotter']:.2f} (target >= {RATIO_TARGET})")
    print("targets: lie-trotter 30 M/s (rigid body), 15 M/s (heavy top); torchsde 2.7 M/s")
    for key in ("paper_run", "paper_run_lie_trotter"):
        if key in r:
            p = r[key]
            print(f"paper run, 4e5 particles x {p['steps']} steps ({p['scheme']}): {p['wall_s']:.1f} s (target {PAPER_RUN_TARGET_S:g} s); "
                  f"max | |Pi| - 1 | = {p['max_orbit_drift']:.1e}")
    print(f"wrote {OUT}")
