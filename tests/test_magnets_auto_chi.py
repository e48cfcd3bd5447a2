"""lmax = "auto" for χ(ω): the susceptibility is computed at a degree where its truncation error (against lmax + ΔL)
meets tol (it was returned NOT CONVERGED with "raise lmax", though "auto" means the tool picks the degree); the raising
itself is tested on a closed form in tests/test_truncation.py."""

import re

import math

import numpy as np

from fokker_planck import magnets as mg

KT = 1.380649e-23 * 300.0
MS = 4.8e5


def _oblique(barrier=20.0, damping=0.1, xi=2.0):
    k1 = 1e4
    V = barrier * KT / k1
    d = np.array((math.sin(math.pi / 6), 0.0, math.cos(math.pi / 6)))
    return mg.Magnet(anisotropy=mg.UniaxialAnisotropy(k1=k1), volume=V, saturation_magnetisation=MS, temperature=300.0,
                     damping=damping, field=xi * KT / (MS * V) * d)


def test_auto_returns_chi_converged_at_a_degree_whose_truncation_meets_tol():
    m = _oblique()
    w = np.logspace(-12, 3, 200) / m.neel_time
    P = mg.MagnetProblem(m)
    chi = P.susceptibility(w, direction=(1.0, 0.0, 1.0))
    assert chi.converged, chi.message
    assert chi.lmax >= P.lmax and chi.error <= P.tol  # computed where the truncation meets tol, and says where
    trunc, ref = re.search(r"truncation error ([0-9.e+-]+) of var\(A\) \(against lmax (\d+)\)", chi.message).groups()
    assert float(trunc) <= chi.error and int(ref) > chi.lmax
    # the answer is right to its tolerance: a finer degree agrees (χ relative to the static value)
    ref = mg.MagnetProblem(m, lmax=chi.lmax + 6).susceptibility(w, direction=(1.0, 0.0, 1.0))
    assert ref.converged
    assert np.abs(ref.reduced - chi.reduced).max() / abs(chi.static) <= 2 * P.tol


def test_a_fixed_lmax_is_not_raised():
    m = _oblique()
    P = mg.MagnetProblem(m, lmax=40)
    chi = P.susceptibility(np.array([1.0, 10.0]) / m.neel_time, direction=(1.0, 0.0, 1.0))
    assert chi.lmax == 40
