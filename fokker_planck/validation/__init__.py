"""Invariant-measure validation: the spectral solver against the sampler against the exact law.

:func:`validate_case` runs one case (a :class:`~fokker_planck.io.cases.Case`) in a mode
("quick" for the test suite, "full" for paper-size runs) by its strategy and returns its
checks, Holm-controlled within the case; :func:`validate_cases` runs several and makes all
statistical checks of the report one Holm family (the exit status is one decision, so its
false-alarm rate is held at :data:`FAMILY_ALPHA`), then writes ``report.json``, a
self-contained ``report.html`` and the PNG figures.  Statistics are those of
:mod:`fokker_planck.validation.statistics`.

The package, by what each module owns:
  :mod:`.references`  exact and solver references (densities, laws of h, Γ-marginals);
  :mod:`.checks`      samples, time averages and solver results turned into checks; the claims;
  :mod:`.strategies`  one strategy per [validation] kind (invariant, transient, energy-law,
                      heavy-top, exponent-sum, magnet-ac, magnet-transient): what to run and
                      which checks to apply;
  :mod:`.figures`     the PNG figures of one case;
  :mod:`.report`      the report-wide Holm family, report.json and report.html, figure tags.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Sequence

from fokker_planck.io.cases import Case
from fokker_planck.errors import InvalidParameterError
from fokker_planck.io.provenance import provenance
from fokker_planck.validation.statistics import holm
from fokker_planck.validation.checks import FAMILY_ALPHA, SADDLE_WINDOW, SOLVER_TOL, _energy_law_checks, _uniform_limit_claim, claim_verdict, compare_samples, compare_time_averages
from fokker_planck.validation.references import Reference, rigid_body_uniform_energy_cdf
from fokker_planck.validation.report import _report_wide_holm, figure_tags, write_report
from fokker_planck.validation.strategies import STRATEGIES, strategy_for

__all__ = ["validate_case", "validate_cases", "compare_samples", "compare_time_averages", "FAMILY_ALPHA", "rigid_body_uniform_energy_cdf",
           "Reference", "claim_verdict", "figure_tags", "SADDLE_WINDOW", "STRATEGIES"]

#: private helpers the tests import from here (their home is :mod:`.checks`)
_TESTED_HERE = (_energy_law_checks, _uniform_limit_claim)


# -- one case ------------------------------------------------------------------------
def validate_case(case: Case, *, mode: str = "quick", out: Path | None = None, tag: str | None = None) -> dict:
    """Run the checks of one case; returns a JSON-ready dict (checks, parameters, timings).

    Figures are written to ``out`` (none if None) as ``{tag}-*.png``; ``tag`` defaults to the
    case name (:func:`validate_cases` makes it unique within a report).
    """
    if mode not in ("quick", "full"):
        raise InvalidParameterError(f"mode must be 'quick' or 'full', got {mode!r}")
    case = case.with_mode(mode)
    t0 = time.perf_counter()
    tag = case.name if tag is None else tag
    outcome = strategy_for(case).run(case, out, tag)
    checks = outcome.checks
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
        "info": outcome.info,
        "parameters": case.sections,
        "system": case.system.describe(),
        "timings_s": {**outcome.timings, "total": time.perf_counter() - t0},
        "figures": outcome.figures,
    }


# -- several cases ------------------------------------------------------------------------
def validate_cases(cases: Sequence[Case], *, out: Path, mode: str = "quick", progress=False, figures: bool = True) -> dict:
    """Validate each case, then write ``report.json`` and ``report.html`` (with the figures,
    unless ``figures`` is False) to ``out``; returns the report (its ``summary`` first).

    ``progress``: False (silent), True (a line on stderr per case: its name as it starts, its
    verdict appended as it finishes), or a callable ``progress(index, total, row)`` called as each case
    finishes with its row of the report's summary (:func:`~.report.case_summary`: case,
    verdict, checks passed, smallest p-value, wall time).  A case's verdict as it finishes is
    under Holm over the statistical checks of the cases so far; the final verdicts, over all
    of them, are in the report (they can only be stricter).
    """
    from fokker_planck.validation.report import case_summary, duration_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    made_by = provenance()  # at the start: the revision of the code that runs, not of the tree at the end
    results = []
    tags = figure_tags([c.name for c in cases])
    for i, (case, tag) in enumerate(zip(cases, tags)):
        if progress is True:  # the line is finished by the verdict (or by the one line of an error)
            print(f"[{i + 1}/{len(cases)}] {case.name} ({mode}) ... ", end="", flush=True, file=sys.stderr)
        results.append(validate_case(case, mode=mode, out=out if figures else None, tag=tag))
        _report_wide_holm(results)
        write_report(out, results, mode, made_by)  # after every case: finished work is never lost
        row = case_summary(results[-1])
        if callable(progress):
            progress(i, len(cases), row)
        elif progress:
            p = "—" if row["smallest_p_value"] is None else f"{row['smallest_p_value']:.2g}"
            claims = "".join(f"; claim {v}" for v in row["claims"].values())
            print(f"{row['verdict']} ({row['checks_passed']} checks pass, smallest p = {p}{claims}) "
                  f"in {duration_text(row['wall_time_s'])}", flush=True, file=sys.stderr)
    return write_report(out, results, mode, made_by)
