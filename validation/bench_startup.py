"""Benchmark of start-up (issue 13): `import fokker_planck` and `fokker-planck --help` in fresh
processes, each against a bare interpreter measured in the same run (so the ratio and the
difference hold on a loaded machine too).

Prints its figures and writes them, with the machine and versions, to
validation/results/benchmarks-startup.json.  Run:  .venv/bin/python validation/bench_startup.py
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # measure this checkout

from fokker_planck.io.files import write_json  # noqa: E402
from fokker_planck.io.provenance import provenance  # noqa: E402

OUT = ROOT / "validation" / "results" / "benchmarks-startup.json"


def wall(argv: list[str], repeats: int = 9) -> float:
    """Median wall time of a fresh process running ``argv``."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(argv, cwd=ROOT, capture_output=True, check=True)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> dict:
    py = sys.executable
    cli = [py, "-c", "import sys; from fokker_planck.cli.main import main; sys.exit(main(['--help']))"]
    res = {"provenance": provenance()}
    # interleave so that load changes hit all three alike
    bare, imp, hlp = [], [], []
    for _ in range(3):
        bare.append(wall([py, "-c", "pass"], 3))
        imp.append(wall([py, "-c", "import fokker_planck"], 3))
        hlp.append(wall(cli, 3))
    b, i, h = statistics.median(bare), statistics.median(imp), statistics.median(hlp)
    res["bare_interpreter_s"] = b
    res["import_fokker_planck_s"] = {"wall_s": i, "over_bare_s": i - b, "target_s": 0.3}
    res["help_s"] = {"wall_s": h, "over_bare_s": h - b, "target_s": 0.3}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_json(OUT, res)
    return res


if __name__ == "__main__":
    r = main()
    print(f"bare interpreter {r['bare_interpreter_s'] * 1e3:.0f} ms")
    for k in ("import_fokker_planck_s", "help_s"):
        v = r[k]
        print(f"{k[:-2].replace('_', ' ')}: {v['wall_s'] * 1e3:.0f} ms in a fresh process ({v['over_bare_s'] * 1e3:.0f} ms over a bare interpreter; target 300 ms)")
    print(f"wrote {OUT}")
