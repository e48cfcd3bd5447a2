"""Calibration of the reported errors of spectra and responses (docs/maths.md §9.4, docs/calibration.md).

For each model: the reported errors of λ₁ and λ₄ (spectra, at degrees whose true errors span 1e-2 … 1e-13) or of
τ_int (magnets, at a modest lmax and tol), against the true error from a much finer solve (lmax 56 for rigid bodies,
120 for magnets, tol 1e-12).  The estimate is
calibrated when true ≤ reported ≤ 10 true (a reported error below the solver's precision floor counts as
calibrated when the true error is below it too).  Writes validation/results/calibration-{spectra,magnets}.json and prints
the table.  Run: python validation/calibrate_spectra.py [spectra|magnets] (a few minutes each).
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

import fokker_planck as fp
from fokker_planck import magnets as M

#: errors at or below this are round-off, not truncation: the ratio is not judged there
FLOOR = 1e-12


def rigid(inertia, field=(0.0, 0.0, 0.0), theta=0.5, vectors=None) -> fp.Model:
    A = np.diag(1.0 / np.asarray(inertia, float))
    noise = fp.Noise.isotropic(1.0) if vectors is None else fp.Noise(vectors=vectors)
    return fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=A, field=field), noise=noise, dissipation=fp.Dissipation(theta))


def magnet(kind: str, barrier: float, field=(0.0, 0.0, 0.0), alpha=0.1) -> M.Magnet:
    V, T = 4.18879e-24, 300.0
    k1 = barrier * M.BOLTZMANN * T / V
    an = M.UniaxialAnisotropy(k1=k1, axis=(0, 0, 1)) if kind == "uniaxial" else M.CubicAnisotropy(k1=4 * k1)
    return M.Magnet(anisotropy=an, volume=V, saturation_magnetisation=4.8e5, temperature=T, damping=alpha, field=field)


SPECTRA = [  # (name, model, degrees): each degree's λ₁ and λ₄ (k = 4) against lmax 56
    ("rigid 1:2:3, theta 0.5", rigid([1, 2, 3]), (4, 6, 8)),
    ("rigid 1:2:3, theta 2", rigid([1, 2, 3], theta=2.0), (4, 6, 8, 10, 12)),
    ("rigid 1:2:3, theta 4", rigid([1, 2, 3], theta=4.0), (6, 8, 10, 12, 14)),
    ("rigid 1:1.5:4, field (1,2,3)", rigid([1, 1.5, 4], field=(1, 2, 3), theta=1.0), (8, 10, 12, 14, 16)),
    ("rigid prolate, theta 3", rigid([1, 1, 3], theta=3.0), (6, 8, 10, 12, 14)),
    ("rigid, anisotropic noise", rigid([1, 2, 3], theta=0.0, vectors=[[0.8, 0, 0], [0, 0.3, 0.4]]), (4, 6, 8, 10)),
    ("zeeman b=10, two vectors", fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=(0, 0, 10)),
                                          noise=fp.Noise(vectors=[[0.5, 0, 0], [0, 0.5, 0]]), dissipation=fp.Dissipation(0.0)), (8, 16)),
    ("rigid 1:2:3, theta 6", rigid([1, 2, 3], theta=6.0), (8, 10, 12, 14, 16)),
    ("rigid oblique field, theta 5", rigid([1, 2, 3], field=(2, -1, 1), theta=5.0), (16, 18, 20, 22, 24)),
]
MAGNETS = [  # (name, magnet, lmax, tol)
    ("uniaxial 5 kT", magnet("uniaxial", 5.0), 14, 1e-4),
    ("uniaxial 10 kT", magnet("uniaxial", 10.0), 24, 1e-6),
    ("uniaxial 10 kT, 10 mT at 30 deg", magnet("uniaxial", 10.0, (0.005, 0, 0.00866)), 28, 1e-8),
    ("uniaxial 20 kT, 10 mT at 30 deg", magnet("uniaxial", 20.0, (0.005, 0, 0.00866)), 44, 1e-6),
    ("uniaxial 20 kT, 10 mT at 30 deg", magnet("uniaxial", 20.0, (0.005, 0, 0.00866)), 56, 1e-10),
    ("cubic 3 kT, alpha 0.1", magnet("cubic", 3.0), 48, 1e-6),
    ("cubic 3 kT, alpha 1", magnet("cubic", 3.0, alpha=1.0), 32, 1e-8),
    ("uniaxial 15 kT, alpha 1", magnet("uniaxial", 15.0, alpha=1.0), 30, 1e-12),
]


def verdict(reported: float, true: float) -> str:
    if true <= FLOOR and reported <= 10 * FLOOR:
        return "floor"
    if reported < true:
        return "BELOW"
    return "ok" if reported <= 10 * max(true, FLOOR) else "over x10"


def main(part: str = "all") -> None:
    """Run ``part`` ("spectra", "magnets" or "all"); each part's rows are kept in its own file and the table
    printed is of every part run so far (the parts can be run one at a time on a busy machine)."""
    rows = []
    for name, model, degrees in SPECTRA if part in ("spectra", "all") else ():
        ref = fp.FokkerPlanckProblem(model, lmax=56, tol=1e-12).spectrum(k=4)
        for L in degrees:  # tol only decides where precision is refined; 1e-12 refines wherever it matters
            s = fp.FokkerPlanckProblem(model, lmax=L, tol=1e-12).spectrum(k=4)
            for i in (0, 3):
                true = float(abs(s.eigenvalues[i] - ref.eigenvalues[i]) / abs(ref.eigenvalues[i]))
                rows.append(dict(model=name, quantity=f"lambda_{i + 1}", lmax=L, tol=1e-12, reported=float(s.errors[i]),
                                 true=true, converged=s.converged))
    for name, mag, L, tol in MAGNETS if part in ("magnets", "all") else ():
        r = M.MagnetProblem(mag, lmax=L, tol=tol).relaxation(k=0)
        ref = M.MagnetProblem(mag, lmax=120, tol=1e-12).relaxation(k=0)
        true = abs(r.integral_time / ref.integral_time - 1)
        rows.append(dict(model="magnet " + name, quantity="tau_int", lmax=L, tol=tol, reported=r.errors["integral_time"],
                         true=true, converged=r.converged))
    for row in rows:
        row["ratio"] = row["reported"] / max(row["true"], 1e-300)
        row["verdict"] = verdict(row["reported"], row["true"])
    results = pathlib.Path(__file__).with_name("results")
    results.mkdir(exist_ok=True)
    for name in ("spectra", "magnets"):
        mine = [r for r in rows if r["quantity"].startswith("lambda") == (name == "spectra")]
        if mine:
            (results / f"calibration-{name}.json").write_text(json.dumps(mine, indent=1) + "\n")
    rows = [r for name in ("spectra", "magnets") if (results / f"calibration-{name}.json").exists()
            for r in json.loads((results / f"calibration-{name}.json").read_text())]
    print("| model | quantity | lmax | tol | reported | true | reported/true | verdict |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['model']} | {r['quantity']} | {r['lmax']} | {r['tol']:g} | {r['reported']:.2g} | {r['true']:.2g} | "
              f"{r['ratio']:.3g} | {r['verdict']} |")


if __name__ == "__main__":
    import sys

    main(sys.argv[1] if len(sys.argv) > 1 else "all")
