"""The report of several cases: one Holm family over all of them, ``report.json`` and a
self-contained ``report.html`` (figures embedded), and unique figure tags.

:func:`_report_wide_holm` makes all statistical checks of the report one Holm family (the
exit status is one decision, so its false-alarm rate is held at
:data:`~.checks.FAMILY_ALPHA`), and the paper's claims another; :func:`write_report` writes
both files (the HTML through a temporary file, so a reader never sees half of it).
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Sequence

from ..files import write_json
from ..statistics import Check, holm
from .checks import FAMILY_ALPHA, claim_verdict

__all__ = ["figure_tags", "write_report"]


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
    report = {"passed": all(r["passed"] for r in results), "mode": mode, "cases": results, "provenance": made_by,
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


def _html(report: dict, out: Path) -> str:
    prov = report["provenance"]
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>fokker_planck validation report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}table{border-collapse:collapse;font-size:13px}"
        "td,th{border:1px solid #ccc;padding:3px 6px}th{background:#eee}.pass{color:#070;font-weight:bold}.fail{color:#b00;font-weight:bold}"
        ".claim{color:#a60;font-weight:bold}img{max-width:100%}pre{background:#f6f6f6;padding:6px;font-size:12px;overflow-x:auto}</style></head><body>",
        "<h1>fokker_planck: invariant-measure validation</h1>",
        f"<p>Overall: <span class='{'pass' if report['passed'] else 'fail'}'>{'PASS' if report['passed'] else 'FAIL'}</span> — mode <b>{report['mode']}</b>; "
        f"the statistical checks of the whole report are one Holm family at family-wise α = {report['family_alpha']} "
        "(the paper's claims are a family of their own).</p>",
        "<h2>Provenance</h2><table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in prov.items()) + "</table>",
    ]
    for r in report["cases"]:
        ok = r["passed"]
        parts.append(f"<h2>{html.escape(r['case'])}: <span class='{'pass' if ok else 'fail'}'>{'PASS' if ok else 'FAIL'}</span></h2>")
        parts.append(f"<p>case file <code>{html.escape(r['case_file'])}</code>; timings (s): {html.escape(json.dumps({k: round(v, 2) for k, v in r['timings_s'].items()}))}</p>")
        parts.append("<table><tr><th>check</th><th>kind</th><th>statistic</th><th>dof</th><th>p-value</th><th>Holm threshold / tolerance</th><th>verdict</th><th>detail</th></tr>")
        for c in r["checks"]:
            if c["kind"] == "claim":
                verdict = f"<span class='claim'>{claim_verdict(c)}</span>"
            else:
                verdict = f"<span class='{'pass' if c['passed'] else 'fail'}'>{'pass' if c['passed'] else 'FAIL'}</span>"
            thr = c["tolerance"] if c["kind"] == "deterministic" else c["extra"].get("holm_threshold")
            parts.append(f"<tr><td>{html.escape(c['name'])}</td><td>{c['kind']}</td><td>{_fmt(c['statistic'])}</td><td>{_fmt(c['dof'])}</td>"
                         f"<td>{_fmt(c['p_value'])}</td><td>{_fmt(thr)}</td><td>{verdict}</td><td>{html.escape(c['detail'])}</td></tr>")
        parts.append("</table>")
        if r["claims"]:
            parts.append("<p><i>Claims are tests of statements of the paper, reported as they come out; they do not decide the case's verdict.</i></p>")
        for key, fname in r["figures"].items():
            data = base64.b64encode((out / fname).read_bytes()).decode()
            parts.append(f"<h3>{html.escape(key)}</h3><img alt='{html.escape(key)}' src='data:image/png;base64,{data}'>")
        parts.append("<details><summary>parameters, sample sizes, seeds</summary><pre>" + html.escape(json.dumps({"info": r["info"], "parameters": r["parameters"], "system": r["system"]}, indent=1, default=str)) + "</pre></details>")
    parts.append("</body></html>")
    return "\n".join(parts)
