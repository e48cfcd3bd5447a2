"""The report of several cases: one Holm family over all of them, ``report.json`` and a
self-contained ``report.html`` (figures embedded), and unique figure tags.

:func:`_report_wide_holm` makes all statistical checks of the report one Holm family (the
exit status is one decision, so its false-alarm rate is held at
:data:`~.checks.FAMILY_ALPHA`), and the paper's claims another; :func:`write_report` writes
both files (the HTML through a temporary file, so a reader never sees half of it).

report.json begins with a short ``summary`` (overall verdict, mode, and per case: what was
compared, its verdict, its smallest p-value, its wall time: :func:`case_summary`), then the
complete record.  report.html begins with the same summary as a table; each case then has
its physical parameters as a table, its timings in readable units, its checks (the "dof / n"
column: the degrees of freedom of a χ² test, the sample size n of a KS test, — otherwise)
and its figures.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from pathlib import Path
from typing import Sequence

from fokker_planck.io.files import write_json
from fokker_planck.io.progress import duration
from fokker_planck.validation.checks import FAMILY_ALPHA, claim_verdict
from fokker_planck.validation.statistics import Check, holm

__all__ = ["figure_tags", "write_report", "case_summary", "duration_text", "COMPARED"]

#: what each [validation] kind compares (the summary table's "compared" column)
COMPARED = {
    "invariant": "steady state: solver vs sampler time averages (moments, bins) and final states (law of h)",
    "energy-law": "steady state as 'invariant', and the sampler's law of h vs the exact uniform-measure law",
    "transient": "evolution from a von Mises–Fisher start: solver vs iid samples at each output time",
    "heavy-top": "sampler only: Casimirs, the Γ-marginal, the |Π| bound of §6.3 (paper's claims)",
    "exponent-sum": "sum of the Lyapunov exponents: sampler tangent dynamics vs solver E∞h",
    "magnet-ac": "magnet under an AC field: sampler Fourier coefficients of <m·e> over whole periods vs the harmonic-balance periodic state",
    "magnet-transient": "magnet from a point start: sampler <m·e>(t) vs the backward equation",
}


def duration_text(seconds: float | None) -> str:
    """A wall time for a reader: "0.42 s", "12.3 s", "1 min 05 s", "2 h 03 min"."""
    if seconds is None or not math.isfinite(seconds):
        return "—"
    if seconds < 10:
        return f"{seconds:.2g} s" if seconds < 1 else f"{seconds:.1f} s"
    return duration(seconds)


def _compared(r: dict) -> str:
    kind = (r.get("parameters") or {}).get("validation", {}).get("kind", "")
    system = (r.get("parameters") or {}).get("system", {}).get("kind", "")
    text = COMPARED.get(kind, kind)
    if system == "so4-rigid-body":
        text = text.replace("(moments, bins) and final states (law of h)", "(products of harmonics)").replace("steady state", "S² × S² steady state")
    if kind in ("invariant", "transient") and any("vs exact" in c["name"] for c in r["checks"]):
        text += "; and vs the exact law"
    return text


def case_summary(r: dict) -> dict:
    """One row of the summary: case, what was compared, verdict (PASS/FAIL of its own checks;
    the paper's claims apart), the number of checks passed, the smallest p-value of its
    statistical checks (None if it has none) and its wall time (s and as text)."""
    own = [c for c in r["checks"] if c["kind"] != "claim"]
    ps = [c["p_value"] for c in r["checks"] if c["kind"] == "statistical" and c["p_value"] is not None]
    total = r.get("timings_s", {}).get("total")
    return {"case": r["case"], "compared": _compared(r), "verdict": "PASS" if r["passed"] else "FAIL",
            "checks_passed": f"{sum(bool(c['passed']) for c in own)}/{len(own)}",
            "smallest_p_value": min(ps) if ps else None, "wall_time_s": total, "wall_time": duration_text(total),
            "claims": {c["name"]: claim_verdict(c) for c in r["checks"] if c["kind"] == "claim"}}


def figure_tags(names: Sequence[str]) -> list[str]:
    """One tag per case, unique within a report: the name, then name-2, name-3, … in order
    for repeated names (two case files a/x.toml and b/x.toml), skipping any tag in use."""
    taken = set(names)
    seen: set[str] = set()
    tags = []
    for name in names:
        tag, k = name, 1
        while tag in seen or (k > 1 and tag in taken):
            k += 1
            tag = f"{name}-{k}"
        seen.add(tag)
        tags.append(tag)
    return tags


def _report_wide_holm(results: list[dict]) -> None:
    """One family for the whole report: the exit status is one decision, so its false-alarm
    rate is held at FAMILY_ALPHA over all statistical checks of all cases (claims apart)."""
    for kinds in (("statistical",), ("claim",)):
        pairs = [(d, Check(**d)) for r in results for d in r["checks"] if d["kind"] in kinds]
        holm([c for _, c in pairs], alpha=FAMILY_ALPHA, kinds=kinds)
        for d, c in pairs:
            d["passed"] = c.passed
            d["extra"]["holm_threshold"] = c.extra["holm_threshold"]
    n_stat = sum(d["kind"] == "statistical" for r in results for d in r["checks"])
    for r in results:
        r["passed"] = all(d["passed"] for d in r["checks"] if d["kind"] != "claim")
        r["multiple_testing"] = f"Holm over the {n_stat} statistical checks of the report"


def write_report(out: Path, results: list, mode: str, made_by: dict) -> dict:
    """Write ``report.json`` and ``report.html`` of the case results to ``out``; returns the report."""
    passed = all(r["passed"] for r in results)
    summary = {"passed": passed, "mode": mode, "cases": [case_summary(r) for r in results],
               "wall_time": duration_text(sum(r.get("timings_s", {}).get("total", 0.0) for r in results))}
    report = {"summary": summary, "passed": passed, "mode": mode, "cases": results, "provenance": made_by,
              "family_alpha": FAMILY_ALPHA,
              "multiple_testing": "Holm step-down over all statistical checks of the report (the paper's claims are a separate family)"}
    write_json(out / "report.json", report)
    tmp = out / ".report.html.tmp"
    tmp.write_text(_html(report, out))
    tmp.replace(out / "report.html")
    return report


def _fmt(v, digits=4):
    if v is None:
        return "—"
    if isinstance(v, float):
        if v == 0 or (1e-3 <= abs(v) < 1e5):
            return f"{v:.{digits}g}"
        return f"{v:.{digits - 1}e}"
    return html.escape(str(v))


def _test_of(c: dict) -> tuple[str, str]:
    """(the test, its dof or sample size) of a check, for the checks table."""
    if c["kind"] == "deterministic":
        return "tolerance", "—"
    name = c["name"]
    if "KS" in name:
        m = re.search(r"\bn = (\d+)", c.get("detail", ""))
        return "Kolmogorov–Smirnov", f"n = {m.group(1)}" if m else "—"
    if c.get("dof") is not None:
        return "χ²", f"{int(c['dof'])} dof"
    return "z (normal)", "—"


def _value(v) -> str:
    if isinstance(v, float):
        return _fmt(v)
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(a, (list, tuple)) for a in v):
            return "[" + "; ".join(" ".join(_value(b) for b in a) for a in v) + "]"
        return "(" + ", ".join(_value(a) for a in v) + ")"
    if v is None:
        return "—"
    return html.escape(str(v))


#: the sections of a case shown in its parameters table (the rest is in report.json)
_PHYSICAL = ("system", "noise", "dissipation", "initial")
_RUN_INFO = ("particles", "dt", "t_end", "burn_in", "scheme", "seed", "lmax", "effective_sample_size", "times")


def _parameters_table(r: dict) -> str:
    rows = []
    params = r.get("parameters") or {}
    system_kind = params.get("system", {}).get("kind")
    for sec in _PHYSICAL:
        for k, v in (params.get(sec) or {}).items():
            if v is None or (sec == "noise" and k == "eta" and system_kind != "heavy-top"):
                continue
            if sec == "initial" and params.get("initial", {}).get("kind") != "von-mises-fisher" and k != "kind":
                continue
            rows.append(f"<tr><th>[{sec}] {html.escape(k)}</th><td>{_value(v)}</td></tr>")
    info = r.get("info") or {}
    for k in _RUN_INFO:
        if k in info and info[k] is not None:
            rows.append(f"<tr><th>run: {html.escape(k.replace('_', ' '))}</th><td>{_value(info[k])}</td></tr>")
    return "<table class='params'>" + "".join(rows) + "</table>"


def _html(report: dict, out: Path) -> str:
    prov = report["provenance"]
    summary = report["summary"]
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>fokker_planck validation report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}table{border-collapse:collapse;font-size:13px;margin:0.5em 0}"
        "td,th{border:1px solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}th{background:#eee}.pass{color:#070;font-weight:bold}.fail{color:#b00;font-weight:bold}"
        ".claim{color:#a60;font-weight:bold}img{max-width:100%}pre{background:#f6f6f6;padding:6px;font-size:12px;overflow-x:auto}"
        "table.params th{font-weight:normal;background:#f4f4f4}</style></head><body>",
        "<h1>fokker_planck: invariant-measure validation</h1>",
        f"<p>Overall: <span class='{'pass' if report['passed'] else 'fail'}'>{'PASS' if report['passed'] else 'FAIL'}</span> — mode <b>{report['mode']}</b>, "
        f"{len(report['cases'])} cases in {summary['wall_time']}; "
        f"the statistical checks of the whole report are one Holm family at family-wise α = {report['family_alpha']} "
        "(the paper's claims are a family of their own, reported as holds/refuted; they do not decide a verdict).</p>",
        "<h2>Summary</h2><table><tr><th>case</th><th>compared</th><th>verdict</th><th>checks passed</th><th>smallest p-value</th><th>wall time</th></tr>",
    ]
    for row, r in zip(summary["cases"], report["cases"]):
        claims = "".join(f"<br><span class='claim'>claim: {html.escape(v)}</span>" for v in row["claims"].values())
        parts.append(f"<tr><td><a href='#{html.escape(r['tag'])}'>{html.escape(row['case'])}</a></td><td>{html.escape(row['compared'])}</td>"
                     f"<td><span class='{'pass' if row['verdict'] == 'PASS' else 'fail'}'>{row['verdict']}</span>{claims}</td><td>{row['checks_passed']}</td>"
                     f"<td>{_fmt(row['smallest_p_value'])}</td><td>{row['wall_time']}</td></tr>")
    parts.append("</table>")
    for r in report["cases"]:
        ok = r["passed"]
        parts.append(f"<a id='{html.escape(r['tag'])}'></a><h2>{html.escape(r['case'])}: <span class='{'pass' if ok else 'fail'}'>{'PASS' if ok else 'FAIL'}</span></h2>")
        t = r["timings_s"]
        timing = ", ".join(f"{k.removesuffix('_s')} {duration_text(v)}" for k, v in t.items())
        parts.append(f"<p>case file <code>{html.escape(r['case_file'])}</code>; wall time: {html.escape(timing)}</p>")
        parts.append("<h3>parameters</h3>" + _parameters_table(r))
        parts.append("<h3>checks</h3><table><tr><th>check</th><th>kind</th><th>test</th><th>statistic</th><th>dof / n</th><th>p-value</th>"
                     "<th>Holm threshold / tolerance</th><th>verdict</th><th>detail</th></tr>")
        for c in r["checks"]:
            if c["kind"] == "claim":
                verdict = f"<span class='claim'>{claim_verdict(c)}</span>"
            else:
                verdict = f"<span class='{'pass' if c['passed'] else 'fail'}'>{'pass' if c['passed'] else 'FAIL'}</span>"
            thr = c["tolerance"] if c["kind"] == "deterministic" else c["extra"].get("holm_threshold")
            test, size = _test_of(c)
            parts.append(f"<tr><td>{html.escape(c['name'])}</td><td>{c['kind']}</td><td>{test}</td><td>{_fmt(c['statistic'])}</td><td>{size}</td>"
                         f"<td>{_fmt(c['p_value'])}</td><td>{_fmt(thr)}</td><td>{verdict}</td><td>{html.escape(c['detail'])}</td></tr>")
        parts.append("</table>")
        if r["claims"]:
            parts.append("<p><i>Claims are tests of statements of the paper, reported as they come out; they do not decide the case's verdict.</i></p>")
        for key, fname in r["figures"].items():
            data = base64.b64encode((out / fname).read_bytes()).decode()
            parts.append(f"<h3>{html.escape(key)}</h3><img alt='{html.escape(key)}' src='data:image/png;base64,{data}'>")
        parts.append("<details><summary>all parameters, sample sizes, seeds</summary><pre>" + html.escape(json.dumps({"info": r["info"], "parameters": r["parameters"], "system": r["system"]}, indent=1, default=str)) + "</pre></details>")
    parts.append("<h2>Provenance</h2><table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in prov.items()) + "</table>")
    parts.append("</body></html>")
    return "\n".join(parts)
