"""The README table of the magnet checks: for every comparison in tests/test_magnets.py, the formula, its range,
our number, the reference number and their difference (with the test's tolerance).

The reference formulas are the tests' own (imported from tests/test_magnets.py, where each is stated and cited).
Writes validation/results/magnet-table.md and prints it.  Run from the repository root:

    .venv/bin/python validation/magnet_table.py        (about a minute)
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fokker_planck import magnets as mg  # noqa: E402
from tests import test_magnets as T  # noqa: E402

OUT = ROOT / "validation" / "results" / "magnet-table.md"


def rel(a, b):
    return abs(a / b - 1)


def main() -> str:
    rows: list[tuple] = []

    def add(check, formula, rng, ours, ref, diff, tol):
        rows.append((check, formula, rng, f"{ours:.12g}", f"{ref:.12g}", f"{diff:.1e}", tol))

    # zero field: τ_int exact, τ_ef
    for s in (1.0, 5.0, 10.0, 20.0, 40.0):
        r = mg.MagnetProblem(T.uniaxial(s), lmax="auto").relaxation(k=0)
        ex = T.tau_int_zero_field(s)
        add("τ_int/τ_N, zero field", "exact integral (Coffey et al. PRE 49, 1869 (1994); Garanin PRE 54, 3250 (1996))", f"σ = {s:g}",
            r.integral_time_reduced, ex, rel(r.integral_time_reduced, ex), "1e-10 rel.")
        if s in (1.0, 20.0):
            ef = T.tau_ef_zero_field(s)
            add("τ_ef/τ_N, zero field", "2⟨z²⟩/(1 - ⟨z²⟩)", f"σ = {s:g}", r.effective_time_reduced, ef, rel(r.effective_time_reduced, ef), "1e-10 rel.")
    for s, xi in ((5.0, 1.0), (10.0, 2.0), (20.0, 4.0)):
        r = mg.MagnetProblem(T.uniaxial(s, xi=xi), lmax="auto").relaxation(k=0)
        ex = T.tau_int_axial(s, xi)
        add("τ_int/τ_N, field along the axis", "exact 1-D integral (15.11)", f"σ = {s:g}, ξ = {xi:g}", r.integral_time_reduced, ex,
            rel(r.integral_time_reduced, ex), "1e-9 rel.")
    # λ₁ series and Brown
    for s in (1e-3, 1e-2, 0.1):
        r = mg.MagnetProblem(T.uniaxial(s), lmax=16).relaxation(k=1)
        lam = -r.eigenvalues_reduced[0].real
        ref = 1 - 0.4 * s + 48 / 875 * s * s
        add("λ₁τ_N, low barrier", "1 - 2σ/5 + 48σ²/875 + O(σ³)", f"σ = {s:g}", lam, ref, abs(lam - ref), f"σ³/10 = {s**3 / 10:.0e} abs.")
    for s in (20.0, 30.0, 40.0):
        P = mg.MagnetProblem(T.uniaxial(s), lmax="auto")
        r = P.relaxation(k=0)
        lam = -r.block_eigenvalues[0].real * P.magnet.neel_time
        ref = 2 / math.sqrt(math.pi) * s**1.5 * math.exp(-s)
        add("λ₁τ_N, high barrier, zero field", "Brown (1963): (2/√π)σ^{3/2}e^{-σ}", f"σ = {s:g}", lam, ref, rel(lam, ref), f"1.5/σ = {1.5 / s:.2g} rel.")
    for s in (10.0, 20.0, 30.0):
        for h in (0.1, 0.3):
            lam = T.slowest_rate(T.uniaxial(s, xi=2 * s * h))
            ref = T.brown_aharoni(s, h)
            add("λ₁τ_N, field along the axis", "Brown–Aharoni", f"σ = {s:g}, h = {h:g}", lam, ref, rel(lam, ref), f"1.5/ΔE = {1.5 / (s * (1 - h) ** 2):.2g} rel.")
    # transverse field
    for s, alphas in ((10.0, (1.0, 0.3, 0.1, 0.03)), (20.0, (1.0, 0.1))):
        h = 0.3
        for a in alphas:
            lam = T.slowest_rate(T.uniaxial(s, damping=a, xi=2 * s * h, field_dir=(1.0, 0.0, 0.0)))
            mm = T.melnikov_meshkov_transverse(s, h, a)
            ihd = T.kramers_langer_transverse(s, h, a)
            tol = f"1/ΔE = {1 / (s * (1 - h) ** 2):.2g} rel."
            add("λ₁τ_N, transverse field", "Mel'nikov–Meshkov turnover × Kramers–Langer", f"σ = {s:g}, h = 0.3, α = {a:g}", lam, mm, rel(lam, mm), tol)
            add("λ₁τ_N, transverse field", "Kramers–Langer (IHD) alone", f"σ = {s:g}, h = 0.3, α = {a:g}", lam, ihd, rel(lam, ihd),
                tol + (" (fails below α ≈ 1/S: VLD)" if a < 0.05 else ""))
    # cubic
    for k1, barrier in ((1e4, 15.0), (-1e4, 10.0)):
        s = barrier * (4 if k1 > 0 else 12)
        V = s * T.KT / abs(k1)
        magnet = mg.Magnet(anisotropy=mg.CubicAnisotropy(k1=k1), volume=V, saturation_magnetisation=T.MS, temperature=T.T, damping=1.0)

        def f(m, magnet=magnet):
            return magnet.energy(m) / T.KT

        ref = 4 * T.langer_rate(f, (0, 0, 1.0), (1, 1, 0.0), 1.0) if k1 > 0 else 2 * T.langer_rate(f, (1, 1, 1.0), (1, 1, 0.0), 1.0)
        r = mg.MagnetProblem(magnet, lmax="auto").relaxation(k=0, direction=(0, 0, 1))
        lam = np.sort(-r.block_eigenvalues.real * magnet.neel_time)
        add("λ₁τ_N, cubic " + ("K₁ > 0" if k1 > 0 else "K₁ < 0"), "Langer, " + ("4Γ (octahedron of ⟨100⟩ wells)" if k1 > 0 else "2Γ (cube of ⟨111⟩ wells)"),
            f"barrier {barrier:g} kT, α = 1", lam[0], ref, rel(lam[0], ref), f"1/ΔE = {1 / barrier:.2g} rel.")
    # static susceptibility, Langevin
    magnet = T.uniaxial(8.0, damping=0.3, xi=1.5, field_dir=(1.0, 0.0, 1.0))
    P = mg.MagnetProblem(magnet, lmax="auto")
    chi = P.susceptibility(np.array([0.0]), direction=(1, 2, 2))
    var = T.gibbs_variance(P, (1, 2, 2))
    add("χ̃(0)", "var(m·e) of the Gibbs law (fluctuation–dissipation)", "8 kT, ξ = 1.5 at 45°, e ∝ (1, 2, 2)", chi.reduced[0].real, var, rel(chi.reduced[0].real, var), "1e-10 rel.")
    for xi in (0.5, 3.0):
        m = mg.Magnet(anisotropy=mg.TensorAnisotropy(tensor=np.zeros((3, 3))), volume=1e-24, saturation_magnetisation=T.MS, temperature=T.T,
                      damping=0.5, field=xi * T.KT / (T.MS * 1e-24) * np.array([0.6, 0.0, 0.8]))
        r = mg.MagnetProblem(m, lmax="auto").magnetisation()
        L = 1 / math.tanh(xi) - 1 / xi
        ours = float(r.mean @ np.array([0.6, 0.0, 0.8]))
        add("⟨m⟩, no anisotropy", "Langevin L(ξ) = coth ξ - 1/ξ", f"ξ = {xi:g}", ours, L, abs(ours - L), "1e-10 abs.")
    lines = ["| check | formula (reference) | range | ours | reference | difference | tolerance |", "|---|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(map(str, r)) + " |" for r in rows]
    text = ("Magnet checks (tests/test_magnets.py; printed by validation/magnet_table.py). Time in τ_N; σ = K₁V/kT, ξ = μB/kT, "
            "h = ξ/(2σ), ΔE the escape barrier in kT; 'difference' is relative unless the tolerance says abs.\n\n" + "\n".join(lines) + "\n")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text)
    return text


if __name__ == "__main__":
    print(main())
    print(f"wrote {OUT}")
