"""A magnet case ([system] kind = "magnet") in SI units: its AC field as a drive, its SI summary.

The pieces of a magnet case that the commands and the validation share (docs/maths.md §15).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ac_directions", "ac_drive", "si_description", "add_si", "magnet_parameters"]


def _direction(magnet) -> np.ndarray:
    from fokker_planck.magnets import UniaxialAnisotropy

    B = np.asarray(magnet.field)
    if np.any(B != 0):
        return B / np.linalg.norm(B)
    if isinstance(magnet.anisotropy, UniaxialAnisotropy):
        return np.array(magnet.anisotropy.axis)
    return np.array([0.0, 0.0, 1.0])


def ac_directions(case) -> tuple[np.ndarray, np.ndarray | None]:
    """(e, e′) of a magnet case's AC field ([system] ac_direction, ac_sine_direction), normalised; e defaults to the
    static field's direction, else the uniaxial axis, else e₃ (as :meth:`~fokker_planck.magnets.MagnetProblem.periodic_state`);
    e′ is None for a linearly polarised field."""
    ac = case.ac_field
    e = _direction(case.magnet) if ac["direction"] is None else np.asarray(ac["direction"], float) / np.linalg.norm(ac["direction"])
    e2 = None if ac["sine_direction"] is None else np.asarray(ac["sine_direction"], float) / np.linalg.norm(ac["sine_direction"])
    return e, e2


def ac_drive(case):
    """The :class:`~fokker_planck.sampling.sde.PeriodicDrive` of a magnet case's AC field on its model ``case.system`` and its
    description (SI and model units), or (None, None) when the case has no AC field."""
    from fokker_planck.sampling.sde import PeriodicDrive

    ac = case.ac_field
    if ac is None:
        return None, None
    e, e2 = ac_directions(case)
    mapping = case.magnet.model()
    drive = PeriodicDrive.from_magnet(mapping, amplitude=ac["amplitude"], frequency=ac["angular_frequency"], direction=e, direction2=e2)
    info = {"field": "B(t) = B0 + B1 (e cos(omega t) + e' sin(omega t))", "static_field_T": np.asarray(case.magnet.field).tolist(),
            "amplitude_T": ac["amplitude"], "angular_frequency_rad_per_s": ac["angular_frequency"], "direction": e.tolist(),
            "sine_direction": None if e2 is None else e2.tolist(), "polarisation": "linear" if e2 is None else "rotating" if abs(e @ e2) < 1e-12 else "elliptic",
            "period_s": 2 * math.pi / ac["angular_frequency"], "period_tau_N": drive.period, "omega_tau_N": drive.frequency,
            "model_drive": drive.describe(), "t_zero": "t = 0 at the start of the run"}
    return drive, info


def si_description(case) -> dict:
    """The magnet in SI units, its dimensionless model and units, and ⟨m⟩ at equilibrium (Gibbs law)."""
    from fokker_planck.magnets import gibbs_magnetisation

    magnet = case.magnet
    mm = magnet.model()
    mean, err, _ = gibbs_magnetisation(magnet, np.asarray(magnet.field)[None, :], tol=case["solver"]["tol"])
    return {"magnet": magnet.describe(), "model": mm.describe(), "time_unit": "tau_N (model time t' = t / tau_N)",
            "equilibrium_field": "the static field B0 ([system] field)" + ("; the case's AC field is not in it" if case.ac_field is not None else ""),
            "neel_time_s": magnet.neel_time, "equilibrium_mean_m": mean[0].tolist(), "equilibrium_mean_m_error": float(err[0])}


def add_si(case, summary: dict, command: str) -> None:
    """Add the SI quantities of a magnet case to a command's summary (``summary["magnet"]``) and to its text."""
    if case.magnet is None:
        return
    info = si_description(case)
    tau = info["neel_time_s"]
    if command == "solve" and summary.get("time") not in (None, math.inf):
        info["time_s"] = float(summary["time"]) * tau
    if command == "spectrum" and "eigenvalues" in summary:
        info["eigenvalues_per_s"] = [{"re": z["re"] / tau, "im": z["im"] / tau} for z in summary["eigenvalues"]]
        rt = summary.get("relaxation_time")
        info["relaxation_time_s"] = None if rt is None or not math.isfinite(rt) else float(rt) * tau
    if command == "sample":
        info["dt_s"] = float(summary["dt"]) * tau
        info["time_s"] = float(summary["time"]) * tau
    summary["magnet"] = info
    m = info["equilibrium_mean_m"]
    line = (f"\nmagnet: tau_N = {tau:.6g} s (the model's time unit), barrier {case.magnet.anisotropy_kT:.4g} kT, xi = muB/kT = {case.magnet.zeeman_kT:.4g}; "
            f"<m> at equilibrium{' in the static field B0 (no AC field)' if case.ac_field is not None else ''} ({m[0]:+.6f}, {m[1]:+.6f}, {m[2]:+.6f})")
    if info.get("relaxation_time_s") is not None:
        line += f"; relaxation time 1/|Re lambda_1| = {info['relaxation_time_s']:.6g} s"
    if "time_s" in info:
        line += f"; t = {info['time_s']:.6g} s"
    if "_text" in summary and "\nmagnet: tau_N" not in summary["_text"]:
        summary["_text"] += line


def magnet_parameters(case, out: dict) -> None:
    """run_parameters of a magnet case: the keys of its anisotropy, γ resolved; its model's noise and dissipation."""
    from fokker_planck.io.cases import _MAGNET_ANISOTROPY_KEYS

    magnet = case.magnet
    system = out["system"]
    for k in _MAGNET_ANISOTROPY_KEYS[system["anisotropy"]][1]:
        system.pop(k, None)
    if system.get("anisotropy") == "cubic" and system.get("axes") is None:
        system["axes"] = np.eye(3).tolist()
    system["gyromagnetic_ratio"] = magnet.gyromagnetic_ratio
    model = case.system
    out["noise"] = {"sigma": model.noise.isotropic_sigma, "from": "the magnet (tau_N = 1/sigma^2 in model time)"}
    out["dissipation"] = {"theta": model.dissipation.theta, "form": "casimir", "from": "the magnet (alpha = theta c)"}
