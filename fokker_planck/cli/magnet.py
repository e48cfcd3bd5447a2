"""The command line for magnets ([system] kind = "magnet"): SI quantities in every summary, and ``fokker-planck magnet``.

    fokker-planck magnet CASE --out DIR [--curve field=0:0.1:50] [--chi 1e3:1e9:200] [--probe X,Y,Z]
                             [--ac B1:F [--ac-direction X,Y,Z] [--rotating X,Y,Z]] [--k K] [--lmax N]

``magnet`` writes summary.json (the magnet in SI units, its dimensionless model, ⟨m⟩, the relaxation times
τ_N, τ_int, τ_ef, 1/|Re λ₁| in seconds), and with ``--curve`` curve.csv and magnetisation.png (⟨m⟩ along the
curve's direction against |B|), with ``--chi`` chi.csv, chi-debye.png (χ′, χ″ against f) and chi-cole-cole.png
(χ″ against χ′).  ``--curve field=B0:B1:N``: N field magnitudes B0…B1 [T] along the case's field (else the
uniaxial axis, else e₃); ``--chi F0:F1:N``: N log-spaced frequencies F0…F1 [Hz] (ω = 2πf) of a probe field
along ``--probe`` (default: the field's direction, else the axis).  ``--ac B1:F``: the periodic state under
B(t) = B₀ + B₁(e cos 2πFt + e′ sin 2πFt) (B₁ [T], F [Hz]; e = ``--ac-direction``, default as ``--probe``; e′ =
``--rotating``, default none: a linear field; e′ ⟂ e: a rotating one), written to periodic.csv (t [s], B(t) [T],
⟨m⟩(t) and the moment μ⟨m⟩ [A m²]) and hysteresis.png (μ⟨m⟩·e against B·e), with the loss per cycle [J] and
the loss power [W] (-μ∮⟨m⟩·dB and its rate) and the harmonics of ⟨m⟩ in the summary.  Everything is in SI.
The numerics are :mod:`fokker_planck.magnets`.

The other commands (solve, spectrum, sample, validate) work on the magnet's model (c = σ = 1, θ = α, model
time in τ_N); :func:`add_si` adds the SI quantities to their summaries.  A case's AC field ([system] ac_amplitude,
ac_angular_frequency, ac_direction, ac_sine_direction) is honoured by ``magnet`` (its periodic state, unless --ac
replaces it), ``sample`` (the sampler under :func:`ac_drive`) and ``validate`` with [validation] kind = "magnet-ac";
``solve``, ``spectrum``, ``sweep`` and the other validation kinds refuse it (:func:`refuse_ac`): they would run B₀ alone.
"""

from __future__ import annotations

import csv
import math
import re
import time
from pathlib import Path

import numpy as np

from fokker_planck.cli.shared import UsageError
from fokker_planck.errors import FokkerPlanckError, SolverError
from fokker_planck.io.files import jsonable, write_json
from fokker_planck.io.magnet_cases import _direction, ac_directions, si_description
from fokker_planck.io.provenance import provenance

__all__ = ["cmd_magnet", "parse_curve", "parse_chi", "parse_ac"]


def _range(flag: str, text: str, *, positive: bool) -> tuple[float, float, int]:
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise UsageError(f"{flag} {text}: expected START:STOP:COUNT (numbers, COUNT an integer)") from None
    if not (math.isfinite(a) and math.isfinite(b)) or n < 1 or n > 100000 or (positive and not (a > 0 and b > 0)) or (not positive and (a < 0 or b < 0)):
        raise UsageError(f"{flag} {text}: expected {'START, STOP > 0' if positive else 'START, STOP >= 0'} and 1 <= COUNT <= 100000")
    return a, b, n


def parse_curve(text: str) -> np.ndarray:
    """``field=B0:B1:N`` (or ``B0:B1:N``) -> N field magnitudes [T]."""
    m = re.fullmatch(r"(?:field=)?(.*)", text.strip())
    a, b, n = _range("--curve", m.group(1), positive=False)
    return np.linspace(a, b, n)


def parse_chi(text: str) -> np.ndarray:
    """``F0:F1:N`` -> N log-spaced frequencies [Hz] (one: F0)."""
    a, b, n = _range("--chi", text, positive=True)
    return np.geomspace(a, b, n) if n > 1 else np.array([a])


def parse_ac(text: str) -> tuple[float, float]:
    """``B1:F`` -> (amplitude B₁ [T] > 0, frequency F [Hz] > 0)."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        b, f = float(parts[0]), float(parts[1])
    except ValueError:
        raise UsageError(f"--ac {text}: expected AMPLITUDE_T:FREQUENCY_HZ (two numbers)") from None
    if not (math.isfinite(b) and math.isfinite(f) and b > 0 and f > 0):
        raise UsageError(f"--ac {text}: expected an amplitude [T] > 0 and a frequency [Hz] > 0")
    return b, f


def _vector(flag: str, text: str | None, magnet) -> np.ndarray | None:
    if text is None:
        return None if flag == "--rotating" else _direction(magnet)
    try:
        v = np.array([float(t) for t in text.split(",")])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.any(v != 0):
        raise UsageError(f"{flag} {text}: expected a non-zero direction X,Y,Z")
    return v / np.linalg.norm(v)


def _probe(text: str | None, magnet) -> np.ndarray:
    return _vector("--probe", text, magnet)


# -- fokker-planck magnet ----------------------------------------------------------------------
def _figures(d: Path, curve, chi, f_hz, name: str, periodic=None, moment: float = 1.0) -> list[Path]:
    from fokker_planck.io.plotting import plt, save

    made = []
    if periodic is not None:
        e = periodic.direction
        fig, ax = plt.subplots(figsize=(5.5, 4))
        B, M = periodic.field @ e, moment * (periodic.mean @ e)
        ax.plot(1e3 * np.append(B, B[:1]), np.append(M, M[:1]), "-")
        ax.set_xlabel("B·e [mT]")
        ax.set_ylabel("μ⟨m⟩·e [A m²]")
        ax.set_title(f"{name}: dynamic loop, {periodic.loss_per_cycle:.3g} J per cycle")
        ax.grid(alpha=0.3)
        made.append(save(fig, d / "hysteresis.png"))
    if curve is not None:
        fig, ax = plt.subplots(figsize=(5.5, 4))
        Bn = np.linalg.norm(curve.fields, axis=1)
        ax.plot(1e3 * Bn, curve.projection, "-o", ms=3)
        ax.set_xlabel("|B| [mT]")
        ax.set_ylabel("⟨m⟩ · u")
        ax.set_title(f"{name}: magnetisation curve")
        ax.grid(alpha=0.3)
        made.append(save(fig, d / "magnetisation.png"))
    if chi is not None:
        fig, ax = plt.subplots(figsize=(5.5, 4))
        ax.semilogx(f_hz, chi.volume.real, label="χ′")
        ax.semilogx(f_hz, -chi.volume.imag, label="χ″")
        ax.set_xlabel("f [Hz]")
        ax.set_ylabel("volume susceptibility")
        ax.set_title(f"{name}: χ(ω) = χ′ - iχ″")
        ax.legend()
        ax.grid(alpha=0.3)
        made.append(save(fig, d / "chi-debye.png"))
        fig, ax = plt.subplots(figsize=(5, 4.5))
        ax.plot(chi.volume.real, -chi.volume.imag, "-")
        ax.set_xlabel("χ′")
        ax.set_ylabel("χ″")
        ax.set_title(f"{name}: Cole–Cole")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        made.append(save(fig, d / "chi-cole-cole.png"))
    return made


def cmd_magnet(args) -> dict:
    """``fokker-planck magnet``: a magnet case in SI units — ⟨m⟩, τ_N, the relaxation times, and on request the
    magnetisation curve (``--curve``) and χ(ω) with Debye and Cole–Cole figures (``--chi``)."""
    from fokker_planck.cli.shared import _case, _output, law_failure
    from fokker_planck.magnets import MU_0, MagnetProblem, magnetisation_curve

    case = _case(args.case, args)
    magnet = case.magnet
    if magnet is None:
        raise UsageError(f"{case.source}: [system] kind = {case['system']['kind']!r}; 'magnet' needs [system] kind = \"magnet\"")
    if args.k < 0:
        raise UsageError(f"--k {args.k}: expected an integer >= 0")
    fields_T = parse_curve(args.curve) if args.curve else None
    f_hz = parse_chi(args.chi) if args.chi else None
    probe = _probe(args.probe, magnet)
    ac = parse_ac(args.ac) if getattr(args, "ac", None) else None
    ac_source = "--ac" if ac is not None else None
    if ac is None and case.ac_field is not None:  # the case's own AC field ([system] ac_*), unless --ac replaces it
        ac = (case.ac_field["amplitude"], case.ac_field["angular_frequency"] / (2 * math.pi))
        ac_source = case.origin("system", "ac_amplitude")
    if ac is None and (getattr(args, "ac_direction", None) or getattr(args, "rotating", None)):
        raise UsageError("--ac-direction and --rotating need --ac B1:F (or a case with [system] ac_amplitude and ac_angular_frequency)")
    ac_e = _vector("--ac-direction", getattr(args, "ac_direction", None), magnet)
    ac_e2 = _vector("--rotating", getattr(args, "rotating", None), magnet)
    if ac_source is not None and ac_source != "--ac":
        case_e, case_e2 = ac_directions(case)
        ac_e = case_e if getattr(args, "ac_direction", None) is None else ac_e
        ac_e2 = case_e2 if getattr(args, "rotating", None) is None else ac_e2
    out = _output(args, [args.case])
    t0 = time.perf_counter()
    solver = case["solver"]
    try:
        P = MagnetProblem(magnet, lmax=solver["lmax"], tol=solver["tol"])
    except SolverError as exc:
        raise law_failure(case, exc) from None
    except FokkerPlanckError as exc:
        raise case.blame(exc, ("solver", "lmax"), ("solver", "tol")) from None
    try:
        mag = P.magnetisation()
    except FokkerPlanckError as exc:
        raise law_failure(case, exc) from None
    try:
        rel = P.relaxation(k=args.k, direction=probe)
    except SolverError:
        raise
    except FokkerPlanckError as exc:
        raise UsageError(f"--k {args.k}: {exc}") from None
    problems = [f"<m>: {mag.message}"] if not mag.converged else []
    if not rel.converged:
        problems.append(f"relaxation: {rel.message}")
    summary: dict = {"case": case.name, "case_file": case.source, "lmax": P.lmax, "tolerance": P.tol, **si_description(case),
                     "mean_m": {"steady_state": mag.mean.tolist(), "gibbs": mag.gibbs.tolist(), "difference": mag.error, "converged": mag.converged},
                     "relaxation": {"probe": probe.tolist(), "integral_time_s": rel.integral_time, "effective_time_s": rel.effective_time,
                                    "integral_time_tau_N": rel.integral_time_reduced, "effective_time_tau_N": rel.effective_time_reduced,
                                    "eigenvalues_per_s": [{"re": float(z.real), "im": float(z.imag)} for z in rel.eigenvalues],
                                    "relaxation_time_s": None if not math.isfinite(rel.relaxation_time) else rel.relaxation_time,
                                    "slow_block_eigenvalues_per_s": [{"re": float(z.real), "im": float(z.imag)} for z in rel.block_eigenvalues],
                                    "variance": rel.variance, "errors": rel.errors, "converged": rel.converged, "message": rel.message}}
    if ac is not None:
        summary["static_results"] = "mean_m, relaxation, curve and chi are of the static field B0 ([system] field); the AC field's response is 'periodic'"
    curve = chi = None
    if fields_T is not None:
        u = _direction(magnet)
        curve = magnetisation_curve(magnet, np.outer(fields_T, u), lmax=P.lmax, tol=P.tol)
        summary["curve"] = {"direction": u.tolist(), "fields": int(fields_T.size), "method": curve.method, "checked": list(curve.checked),
                            "steady_error": curve.steady_error.tolist(), "max_quadrature_error": float(curve.quadrature_error.max()),
                            "converged": curve.converged, "message": curve.message, "wall_time_s": curve.wall_time_s}
        if not curve.converged:
            problems.append(f"curve: {curve.message}")
    if f_hz is not None:
        chi = P.susceptibility(2 * np.pi * f_hz, direction=probe)
        summary["chi"] = {"probe": probe.tolist(), "frequencies": int(f_hz.size), "f_min_Hz": float(f_hz[0]), "f_max_Hz": float(f_hz[-1]),
                          "static_reduced": chi.static, "static_volume": float(chi.static * MU_0 * magnet.saturation_magnetisation**2 * magnet.volume / magnet.thermal_energy),
                          "error": chi.error, "converged": chi.converged, "message": chi.message, "wall_time_s": chi.wall_time_s}
        if not chi.converged:
            problems.append(f"chi: {chi.message}")
    periodic = None
    if ac is not None:
        B1, f_ac = ac
        periodic = P.periodic_state(amplitude=B1, frequency=2 * np.pi * f_ac, direction=ac_e, sine_direction=ac_e2)
        mu = magnet.moment
        summary["periodic"] = {
            "from": ac_source, "amplitude_T": B1, "frequency_Hz": f_ac, "omega_tau_N": 2 * np.pi * f_ac * magnet.neel_time, "direction": periodic.direction.tolist(),
            "sine_direction": None if periodic.sine_direction is None else periodic.sine_direction.tolist(), "static_field_T": np.asarray(magnet.field).tolist(),
            "loss_per_cycle_J": periodic.loss_per_cycle, "loss_power_W": periodic.loss_power,
            "loss_power_per_volume_W_per_m3": periodic.loss_power / magnet.volume,
            "mean_moment_A_m2": (mu * periodic.harmonics[0].real).tolist(),
            "harmonics_moment_A_m2": [{"k": k, "re": (mu * h.real).tolist(), "im": (mu * h.imag).tolist()} for k, h in enumerate(periodic.harmonics)],
            "harmonic_count": periodic.harmonic_count, "harmonic_tail": periodic.harmonic_tail, "rounding": periodic.rounding,
            "converged": periodic.converged, "message": periodic.message, "wall_time_s": periodic.wall_time_s}
        if not periodic.converged:
            problems.append(f"periodic state: {periodic.message}")
    summary["converged"] = not problems
    summary["message"] = "all results converged" if not problems else "; ".join(problems)
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["provenance"] = provenance()
    with out as d:
        if curve is not None:
            with (d / "curve.csv").open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["B_T", "B_x_T", "B_y_T", "B_z_T", "m_x", "m_y", "m_z", "m_along_u"])
                for Bv, mv, pu in zip(curve.fields, curve.mean, curve.projection):
                    w.writerow([repr(float(np.linalg.norm(Bv))), *map(lambda v: repr(float(v)), Bv), *map(lambda v: repr(float(v)), mv), repr(float(pu))])
        if chi is not None:
            with (d / "chi.csv").open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["f_Hz", "omega_rad_per_s", "omega_tau_N", "chi_reduced_real", "chi_reduced_imag_double_prime", "chi_volume_real", "chi_volume_double_prime"])
                for f, om, x, cr, cv in zip(f_hz, chi.frequencies, chi.reduced_frequencies, chi.reduced, chi.volume):
                    w.writerow([repr(float(v)) for v in (f, om, x, cr.real, -cr.imag, cv.real, -cv.imag)])
        if periodic is not None:
            with (d / "periodic.csv").open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["t_s", "B_x_T", "B_y_T", "B_z_T", "m_x", "m_y", "m_z", "moment_x_A_m2", "moment_y_A_m2", "moment_z_A_m2"])
                for tv, Bv, mv in zip(periodic.times, periodic.field, periodic.mean):
                    w.writerow([repr(float(v)) for v in (tv, *Bv, *mv, *(magnet.moment * mv))])
        if not args.no_plot:
            summary["figures"] = [str(p.name) for p in _figures(d, curve, chi, f_hz, case.name, periodic, magnet.moment)]
        write_json(d / "summary.json", jsonable(summary))
    lines = [f"{case.name}: magnet, lmax {P.lmax}; tau_N = {magnet.neel_time:.6g} s, barrier {magnet.anisotropy_kT:.4g} kT, xi = {magnet.zeeman_kT:.4g}",
             f"  <m> = ({mag.mean[0]:+.10f}, {mag.mean[1]:+.10f}, {mag.mean[2]:+.10f})  (steady state; Gibbs law within {mag.error:.2g})",
             f"  probe m.({probe[0]:.4g}, {probe[1]:.4g}, {probe[2]:.4g}): tau_int = {rel.integral_time:.10g} s, tau_ef = {rel.effective_time:.10g} s"
             + ("" if not math.isfinite(rel.relaxation_time) else f", 1/|Re lambda_1| = {rel.relaxation_time:.10g} s")]
    if curve is not None:
        lines.append(f"  curve: {fields_T.size} fields {fields_T[0]:g}..{fields_T[-1]:g} T; {curve.message}; wrote curve.csv")
    if chi is not None:
        lines.append(f"  chi: {f_hz.size} frequencies {f_hz[0]:g}..{f_hz[-1]:g} Hz; {chi.message}; wrote chi.csv")
    if periodic is not None:
        lines.append(f"  periodic state: B1 = {ac[0]:g} T at {ac[1]:g} Hz{' (rotating)' if periodic.sine_direction is not None else ''}; "
                     f"loss {periodic.loss_per_cycle:.6g} J per cycle, {periodic.loss_power:.6g} W; {periodic.message}; wrote periodic.csv")
    lines.append(("converged" if summary["converged"] else "NOT CONVERGED: " + summary["message"]) + f"; wrote {out.target}")
    summary["_text"] = "\n".join(lines)
    return summary
