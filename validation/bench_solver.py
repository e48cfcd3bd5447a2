"""Benchmark of the spectral solver (issue: steady state, one time step, relaxation time).

Prints its figures and writes them, with the machine and versions, to
validation/results/benchmarks-solver.json.  Run:  .venv/bin/python validation/bench_solver.py
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import fokker_planck as fp
from fokker_planck.io.files import write_json
from fokker_planck.io.provenance import provenance

OUT = Path(__file__).resolve().parent / "results" / "benchmarks-solver.json"


def paper(lmax=None):
    return fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))


COLD = """
import time, json
import fokker_planck as fp
fp.Model, fp.rigid_body, fp.Noise, fp.Dissipation, fp.FokkerPlanckProblem, fp.FokkerPlanckOperator, fp.relaxation_spectrum  # loaded before the clock
t, c = time.perf_counter(), time.process_time()
m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))
{body}
print(json.dumps([time.perf_counter() - t, time.process_time() - c]))
"""
#: the machine's speed, measured in the same run: a fresh interpreter's ``import numpy; numpy.zeros(1)``
NUMPY_REFERENCE = "import time; t = time.perf_counter(); import numpy; numpy.zeros(1); print(time.perf_counter() - t)"
#: the README's call, in a fresh interpreter after the imports: operator, solve, checks, exact-law comparison
COLD_STEADY = "r = fp.FokkerPlanckProblem(m, lmax=32).steady_state(); assert r.converged and r.error_vs_exact < 1e-13"


def cold(body: str, repeats: int = 5, *, cpu: bool = False):
    """Median wall time of ``body`` in fresh interpreters (after the imports); with ``cpu``, also
    the median CPU time of the process (less sensitive to a shared machine) and the least wall time."""
    times = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", COLD.format(body=body)], capture_output=True, text=True, check=True).stdout
        times.append(json.loads(out.strip().splitlines()[-1]))
    wall = statistics.median(t[0] for t in times)
    if not cpu:
        return wall
    return wall, statistics.median(t[1] for t in times), min(t[0] for t in times)


def cold_side_by_side(other: str, repeats: int = 21) -> dict:
    """COLD_STEADY in fresh interpreters alternately from the checkout ``other`` (e.g. the main branch)
    and from this one, so both see the same machine load: median wall and CPU time of each, the least
    wall time, their ratios, and the load average before and after."""
    here = str(Path(__file__).resolve().parents[1])
    code = COLD.format(body=COLD_STEADY).replace("print(json.dumps([", "print(json.dumps([fp.__file__, ")
    runs: dict = {other: [], here: []}
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    for _ in range(repeats):
        for root in runs:
            out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True).stdout
            f, wall, cpu = json.loads(out.strip().splitlines()[-1])
            if not Path(f).resolve().is_relative_to(Path(root).resolve()):
                raise AssertionError(f"the run in {root} imported {f}")
            runs[root].append((wall, cpu))
    stats = {root: {"wall_s": statistics.median(w for w, _ in v), "cpu_s": statistics.median(c for _, c in v), "min_wall_s": min(w for w, _ in v),
                    "p25_wall_s": float(np.percentile([w for w, _ in v], 25))}  # (on a shared machine the lower quantiles move least)
             for root, v in runs.items()}
    a, b = stats[other], stats[here]
    return {"other": other, "this": here, "repeats": repeats, "stats": stats,
            "ratio_wall": b["wall_s"] / a["wall_s"], "ratio_cpu": b["cpu_s"] / a["cpu_s"], "ratio_min_wall": b["min_wall_s"] / a["min_wall_s"],
            "ratio_p25_wall": b["p25_wall_s"] / a["p25_wall_s"],
            "load_average_1min": [load0, os.getloadavg()[0] if hasattr(os, "getloadavg") else None], "call": COLD_STEADY}


def numpy_reference(repeats: int = 9) -> float:
    """Median wall time of ``import numpy; numpy.zeros(1)`` in a fresh interpreter (the machine's speed now)."""
    return statistics.median(float(subprocess.run([sys.executable, "-c", NUMPY_REFERENCE], capture_output=True, text=True, check=True).stdout)
                             for _ in range(repeats))


def warm(fn, repeats: int = 20) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main() -> dict:
    res: dict = {"provenance": provenance()}
    m = paper()
    exact = fp.exact_invariant_density(m)

    # 1. steady state at lmax 32, assembly included, to max relative error <= 1e-12
    def steady32():
        op = fp.FokkerPlanckOperator(m, lmax=32)
        return fp.steady_state(op, exact=exact)

    r = steady32()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    ref = numpy_reference()
    cold_wall, cold_cpu, cold_min = cold(COLD_STEADY, repeats=15, cpu=True)
    warm_s = warm(steady32)
    res["steady_state_lmax32"] = {
        "error_vs_gibbs": r.error_vs_exact,
        "warm_s": warm_s,
        "cold_s": cold_wall,
        "cold_cpu_s": cold_cpu,
        "cold_min_s": cold_min,
        "cold_over_warm": cold_wall / warm_s,
        "numpy_reference_s": ref,
        "cold_over_numpy_reference": cold_wall / ref,
        "load_average_1min": load,
        "cold_call": "fp.FokkerPlanckProblem(model, lmax=32).steady_state() (exact-law comparison included), fresh interpreter, after the imports, "
                     "median of 15 (wall and process CPU time; the least wall time); numpy_reference: a fresh interpreter's import numpy; numpy.zeros(1)",
        "target_s": 0.020,
        "cold_target_s": 0.005,
        "dedalus_reference_s": 0.66,
    }

    # 2. one time step at lmax 63
    op63 = fp.FokkerPlanckOperator(m, lmax=63)
    p63 = fp.FokkerPlanckProblem(m, lmax=63)
    x = p63.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)
    steps = {}
    for name, dt in (("sbdf2", 0.02), ("cnab2", 0.02), ("crank-nicolson", 0.1), ("bdf2", 0.1)):
        st = fp.get_scheme(name).stepper(drift=op63.drift_matrix, diffusion=op63.diffusion_matrix, dt=dt)
        y = st.step(st.step(x))
        t = time.perf_counter()
        n = 300
        for _ in range(n):
            y = st.step(y)
        steps[name] = {"per_step_s": (time.perf_counter() - t) / n, "dt": dt}
    steps["matrix_free_apply"] = {"per_apply_s": warm(lambda: op63.apply(x), 200)}
    steps["sparse_matvec"] = {"per_apply_s": warm(lambda: op63.matrix @ x, 200), "nnz": int(op63.matrix.nnz)}
    res["time_step_lmax63"] = {**steps, "target_s": 0.0006, "dedalus_reference_s": 0.0063}

    # 3. relaxation time at lmax 48, assembly included
    def relax48():
        return fp.relaxation_spectrum(fp.FokkerPlanckOperator(m, lmax=48), k=4)

    s = relax48()
    res["relaxation_time_lmax48"] = {
        "relaxation_time": s.relaxation_time,
        "eigenvalues": [[z.real, z.imag] for z in s.eigenvalues],
        "warm_s": warm(relax48, 10),
        "cold_s": cold("s = fp.relaxation_spectrum(fp.FokkerPlanckOperator(m, lmax=48), k=4)"),
        "target_s": 0.2,
    }

    # 4. the Dedalus comparison run: time stepping at lmax 31 to 1e-10 of the Gibbs state
    p31 = fp.FokkerPlanckProblem(m, lmax=31)
    x0 = p31.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)

    def to_gibbs(method, dt):
        t = time.perf_counter()
        r = p31.evolve(x0, t_end=400.0, output_times=np.arange(dt * 8, 400.0 + 1e-9, dt * 8), method=method, dt=dt)
        err = r.history["error_vs_exact"]
        hit = int(np.argmax(err < 1e-10)) if np.any(err < 1e-10) else None
        return {"dt": dt, "wall_s": time.perf_counter() - t, "t_reach_1e-10": None if hit is None else float(r.history["time"][hit]),
                "final_error": float(err[-1])}

    res["evolve_to_gibbs_lmax31"] = {"bdf2_dt1.25": to_gibbs("bdf2", 1.25), "note": "wall time covers the whole run to t = 400 with observables every 8 steps"}

    # 5. peaked laws: a direct steady state with the exact-law comparison (the Gibbs normaliser
    # built from scratch each time), as the result reports its own wall time, and the normaliser alone
    magnet20 = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([0.0, 0.0, -20.0])), noise=fp.Noise.isotropic(1.0), dissipation=fp.Dissipation(1.0))
    beta16 = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(2.0))
    peaked = {}
    for name, model, lmax in (("rigid body beta 16, lmax 48", beta16, 48), ("uniaxial magnet 20 kT, lmax 64", magnet20, 64)):
        runs = [fp.FokkerPlanckProblem(model, lmax=lmax).steady_state() for _ in range(5)]
        peaked[name] = {"self_reported_wall_s": statistics.median(r.wall_time_s for r in runs), "error_vs_exact": runs[0].error_vs_exact,
                        "converged": runs[0].converged, "target_s": 0.3}
    norm = {}
    for beta in (16.0, 100.0, 1000.0):
        ts = []
        for _ in range(7):
            t = time.process_time()
            g = fp.GibbsDensity(hamiltonian=fp.rigid_body([1, 2, 3]), beta=beta, radius=1.0)
            g.log_z
            ts.append(time.process_time() - t)
        norm[f"beta {beta:g}"] = {"cpu_s": min(ts), "nodes": g.quadrature_nodes, "target_s": 0.010}
    res["peaked_laws"] = {"steady_state": peaked, "gibbs_normaliser_rigid_body": norm,
                          "note": "before issue 8: gibbs-beta-16 direct took 9-11 s (normaliser refined to its 2048-node cap)"}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_json(OUT, res)
    return res


if __name__ == "__main__":
    if len(sys.argv) in (3, 4) and sys.argv[1] == "--compare":  # only the fresh-process steady state, against another checkout [repeats]
        c = cold_side_by_side(sys.argv[2], repeats=int(sys.argv[3]) if len(sys.argv) == 4 else 21)
        for root, v in c["stats"].items():
            print(f"{root}: fresh steady state {v['wall_s'] * 1e3:.2f} ms wall, {v['cpu_s'] * 1e3:.2f} ms CPU (medians of {c['repeats']}), "
                  f"25th percentile {v['p25_wall_s'] * 1e3:.2f} ms, least {v['min_wall_s'] * 1e3:.2f} ms")
        print(f"this / other: wall {c['ratio_wall']:.3f}, CPU {c['ratio_cpu']:.3f}, 25th percentile {c['ratio_p25_wall']:.3f}, least {c['ratio_min_wall']:.3f}; "
              f"load average {c['load_average_1min']}")
        path = OUT.with_name("benchmarks-solver-compare.json")
        write_json(path, {"provenance": provenance(), "cold_steady_side_by_side": c})
        print(f"wrote {path}")
        sys.exit(0)
    r = main()
    s, ts, rl = r["steady_state_lmax32"], r["time_step_lmax63"], r["relaxation_time_lmax48"]
    print(f"steady state lmax 32 (assembly included): warm {s['warm_s'] * 1e3:.1f} ms (target 20 ms; Dedalus 660 ms to 1e-10), error vs Gibbs {s['error_vs_gibbs']:.2e}")
    print(f"fresh-process FokkerPlanckProblem(model, lmax=32).steady_state(), exact law included, after the imports: {s['cold_s'] * 1e3:.1f} ms wall, "
          f"{s['cold_cpu_s'] * 1e3:.1f} ms CPU, least {s['cold_min_s'] * 1e3:.1f} ms (target 5 ms); {s['cold_over_warm']:.2f} x warm, "
          f"{s['cold_over_numpy_reference']:.3f} x a fresh 'import numpy' ({s['numpy_reference_s'] * 1e3:.0f} ms); load average {s['load_average_1min']}")
    for k in ("sbdf2", "cnab2", "crank-nicolson", "bdf2"):
        print(f"one {k} step at lmax 63: {ts[k]['per_step_s'] * 1e3:.3f} ms (target 0.6 ms; Dedalus 6.3 ms)")
    print(f"matrix-free apply at lmax 63: {ts['matrix_free_apply']['per_apply_s'] * 1e3:.3f} ms; sparse matvec {ts['sparse_matvec']['per_apply_s'] * 1e3:.3f} ms (nnz {ts['sparse_matvec']['nnz']})")
    print(f"relaxation time at lmax 48: {rl['relaxation_time']:.10f}; warm {rl['warm_s'] * 1e3:.1f} ms, cold {rl['cold_s'] * 1e3:.1f} ms (target 200 ms)")
    e = r["evolve_to_gibbs_lmax31"]["bdf2_dt1.25"]
    print(f"bdf2, dt = 1.25, lmax 31: 1e-10 of Gibbs reached at t = {e['t_reach_1e-10']}, whole run {e['wall_s']:.2f} s")
    for name, v in r["peaked_laws"]["steady_state"].items():
        print(f"peaked law, {name}: direct steady state with the exact-law comparison {v['self_reported_wall_s'] * 1e3:.1f} ms (target 300 ms), error {v['error_vs_exact']:.2e}, converged {v['converged']}")
    for name, v in r["peaked_laws"]["gibbs_normaliser_rigid_body"].items():
        print(f"Gibbs normaliser, rigid body, {name}: {v['cpu_s'] * 1e3:.2f} ms CPU, {v['nodes']} nodes (target 10 ms)")
    print(f"wrote {OUT}")
