"""Benchmark of the thread defaults (issue 20 §2): the path a user gets against one thread.

Four jobs, each in a fresh interpreter:

* ``so4``: ``fokker-planck solve validation/cases/so4-gibbs.toml --direct`` (SO(4), lmax 16);
* ``sbdf2``: ``FokkerPlanckProblem(paper rigid body, lmax=63).evolve(vMF, t_end=20,
  method="sbdf2", dt=0.02)``: 1,000 steps; the figure is the evolve call's wall time per step;
* ``magnet``: ``fokker-planck magnet`` on a cubic magnet (K1 = 39552.68 J/m³,
  V = 4.18879e-24 m³, Ms = 4.8e5 A/m, T = 300 K, alpha = 0.1, no field, lmax "auto");
* ``validate``: the quick ``fokker-planck validate`` of magnet-uniaxial and transient-vmf.

Settings: ``default`` (the environment without OMP_NUM_THREADS, OPENBLAS_NUM_THREADS and
FOKKER_PLANCK_THREADS: what a user gets), ``single`` (OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
for that process) and, for this tree only, ``two`` (FOKKER_PLANCK_THREADS=2, the override).
``--before DIR`` measures the code in DIR too (e.g. ``git archive REV | tar -x -C DIR``), through
the same start-up.  The runs alternate (A B A B ...); each figure is the median of ``--repeats``
(default 5).  Target: default <= 1.25 x single.  ``--busy 0,1`` repeats it all with 0, then 1
extra process spinning on a core (other jobs' load; the host's load is recorded with every run).
Prints the table and writes validation/results/benchmarks-threads.json.
Run:  flock /tmp/fp-heavy.lock .venv/bin/python validation/bench_threads.py --before DIR --busy 0,1
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "results" / "benchmarks-threads.json"
TARGET = 1.25
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "FOKKER_PLANCK_THREADS")
SETTINGS = {
    "default": {},
    "single": {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
    "two": {"FOKKER_PLANCK_THREADS": "2"},
}
VALIDATE_CASES = ("magnet-uniaxial", "transient-vmf")

CUBIC = """[system]
kind = "magnet"
anisotropy = "cubic"
k1 = 39552.68
volume = 4.18879e-24
saturation_magnetisation = 4.8e5
temperature = 300.0
damping = 0.1
[solver]
lmax = "auto"
"""

# the same start-up for every tree: the package is imported from SRC, not from the installed one
BOOT = """
import sys
src, job, *rest = sys.argv[1:]
sys.meta_path[:] = [f for f in sys.meta_path if not type(f).__module__.startswith("__editable__")]
sys.path.insert(0, src)
if job == "cli":
    from fokker_planck.cli.main import main
    status = main(rest)
    print("@@" + str(status))
    sys.exit(0)
import json, time
import fokker_planck as fp
m = fp.Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.0]), noise=fp.Noise.isotropic(0.5),
             dissipation=fp.Dissipation(theta=0.5))
p = fp.FokkerPlanckProblem(m, lmax=63)
x = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)
t = time.perf_counter()
r = p.evolve(x, t_end=20.0, method="sbdf2", dt=0.02)
print("@@" + json.dumps({"per_step_ms": (time.perf_counter() - t) / 1000 * 1e3, "steps": 1000}))
"""


def job_args(job: str, work: Path) -> list[str]:
    """The arguments of BOOT after SRC for ``job``, writing under ``work``."""
    out = str(work / "out")
    if job == "so4":
        case = str(ROOT / "validation/cases/so4-gibbs.toml")
        return ["cli", "solve", case, "--direct", "--no-plot", "--out", out, "--force"]
    if job == "magnet":
        return ["cli", "magnet", str(work / "cubic.toml"), "--no-plot", "--out", out, "--force"]
    if job == "validate":
        cases = (str(ROOT / f"validation/cases/{c}.toml") for c in VALIDATE_CASES)
        return ["cli", "validate", *cases, "--out", out, "--force"]
    return ["sbdf2"]


def run(src: Path, job: str, setting: str, work: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    env.update(SETTINGS[setting])
    load = os.getloadavg()[0]
    t = time.perf_counter()
    argv = [sys.executable, "-c", BOOT, str(src), *job_args(job, work)]
    p = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=work)
    wall = time.perf_counter() - t
    shutil.rmtree(work / "out", ignore_errors=True)
    tag = [line[2:] for line in p.stdout.splitlines() if line.startswith("@@")]
    if p.returncode != 0 or not tag:
        raise RuntimeError(f"{job} ({setting}, {src}) failed: {p.stderr.strip()[-400:]}")
    out = {"wall_s": wall, "load_1min_before": load}
    if job == "sbdf2":
        out.update(json.loads(tag[-1]))
    else:
        out["exit_status"] = int(tag[-1])
    return out


def figure(job: str, r: dict) -> float:
    """The figure of a run: ms per step for sbdf2, else the process's wall time [s]."""
    return r["per_step_ms"] if job == "sbdf2" else r["wall_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", type=Path, help="a tree of earlier code, measured alongside")
    ap.add_argument("--jobs", default="so4,sbdf2,magnet,validate")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--busy", default="0", help="comma list: extra spinning processes (load)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from fokker_planck.io.files import write_json
    from fokker_planck.io.provenance import provenance

    trees = {"after": ROOT} | ({"before": args.before.resolve()} if args.before else {})
    # "two" (the package's override) is this tree's only: the earlier code ignores the variable
    combos = [(code, s) for code in trees for s in SETTINGS if s != "two" or code == "after"]
    jobs = args.jobs.split(",")
    without = "the environment without " + ", ".join(THREAD_VARIABLES)
    report: dict = {
        "provenance": provenance(), "cpus": os.cpu_count(), "repeats": args.repeats,
        "target_default_over_single": TARGET, "trees": {k: str(v) for k, v in trees.items()},
        "settings": {k: v or without for k, v in SETTINGS.items()},
        "validate_cases": list(VALIDATE_CASES),
        "figure": "sbdf2: ms per step of the evolve call; others: wall time of the process [s]",
        "busy": {},
    }
    with tempfile.TemporaryDirectory(prefix="bench-threads-") as tmp:
        work = Path(tmp)
        (work / "cubic.toml").write_text(CUBIC)
        for busy in map(int, args.busy.split(",")):
            spin = [sys.executable, "-c", "while True: pass"]
            spinners = [subprocess.Popen(spin) for _ in range(busy)]
            try:
                report["busy"][str(busy)] = measure(jobs, trees, combos, args.repeats, work, busy)
            finally:
                for p in spinners:
                    p.kill()
                    p.wait()
    write_json(args.out, report)
    print(f"wrote {args.out}")


def measure(jobs, trees, combos, repeats, work, busy) -> dict:
    """Every job under every combination of tree and setting, alternating, ``repeats`` rounds."""
    out = {}
    for job in jobs:
        runs: dict = {f"{c}/{s}": [] for c, s in combos}
        for _ in range(repeats):
            for code, s in combos:  # alternating: every setting once per round
                runs[f"{code}/{s}"].append(run(trees[code], job, s, work))
        med = {k: statistics.median(figure(job, r) for r in v) for k, v in runs.items()}
        ratios = {code: med[f"{code}/default"] / med[f"{code}/single"] for code in trees}
        out[job] = {"median": med, "default_over_single": ratios,
                    "meets_target": ratios["after"] <= TARGET, "runs": runs}
        unit = "ms/step" if job == "sbdf2" else "s"
        figures = ", ".join(f"{k} {v:.3f} {unit}" for k, v in med.items())
        ratio = ", ".join(f"{c} {x:.2f}" for c, x in ratios.items())
        print(f"busy {busy}, {job}: {figures}; default/single {ratio}", flush=True)
    return out


if __name__ == "__main__":
    main()
