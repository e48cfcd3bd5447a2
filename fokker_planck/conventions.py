"""The conventions of the package, named in one place.

Geometry
    The coadjoint orbit is the sphere S²_c = {Π ∈ R³ : |Π| = c}.  A point is written
    Π = c n with n the unit vector of colatitude ϑ ∈ [0, π] (measured from +e₃) and
    longitude φ ∈ [0, 2π):  n = (sin ϑ cos φ, sin ϑ sin φ, cos ϑ).
Measure and normalisation
    Densities are normalised against the area element dA = c² dΩ of S²_c:
    ∫ P dA = 1, so the uniform density is 1/(4πc²).  Quadrature weights returned by
    the package are area weights: they sum to 4πc².
Spherical harmonics
    Orthonormal on the *unit* sphere (∫ |Y_lm|² dΩ = 1), with the Condon–Shortley
    phase (Y₁₁ = -√(3/8π) sin ϑ e^{iφ}); this is SHTns' default ``sht_orthonormal``.
Real spectral basis (the coefficient vector ``x`` the solver works with)
    B_l0 = Y_l0,  C_lm = √2 Re Y_lm,  S_lm = √2 Im Y_lm  (m > 0), orthonormal on the
    unit sphere.  A density is P(Π) = Σ_k x_k B_k(Π/c).  The vector ``x`` stores first
    the cosine part for every SHTns index (m ≥ 0, SHTns' m-major order), then the sine
    part for every SHTns index with m > 0.  Its length is (lmax + 1)².
    With SHTns' complex coefficients z (m ≥ 0) of a real field,
    f = Σ_l z_l0 Y_l0 + Σ_{m>0} 2 Re(z_lm Y_lm), hence x_C = √2 Re z, x_S = -√2 Im z
    for m > 0 and x_C = Re z for m = 0.
Grid
    Gauss–Legendre in cos ϑ times a uniform longitude grid; SHTns flags
    ``sht_gauss | SHT_PHI_CONTIGUOUS``, so spatial arrays have shape (nlat, nphi).
Rotation generators
    (L_j f)(Π) = (e_j × Π)·∇f, so L₃ = ∂_φ.  They do not depend on c.
Signs of the dynamics (docs/maths.md §3)
    dΠ = [Π × ∇h + θ Π × (Π × ∇h)] dt + Σ_i Π × σ_i ∘ dW_i  (Stratonovich),
    i.e. dΠ = (ω(Π) dt - Σ_i σ_i ∘ dW_i) × Π with ω = -(∇h + θ Π × ∇h).
"""

from __future__ import annotations

import contextlib
import io
import sys


def _import_shtns_quietly():
    """Import SHTns without its banner on standard output (it would corrupt --json).

    The banner is a Python ``print`` at import time (``shtns.py``), so redirecting
    ``sys.stdout`` for the import is enough, wherever standard output goes.
    """
    if "shtns" in sys.modules:
        return sys.modules["shtns"]
    with contextlib.redirect_stdout(io.StringIO()):
        import shtns as mod
    return mod


shtns = _import_shtns_quietly()

__all__ = [
    "SHTNS_NORM",
    "SHTNS_GRID_FLAGS",
    "MIN_NLAT",
    "CONDON_SHORTLEY_PHASE",
]

#: SHTns normalisation: orthonormal on the unit sphere, Condon–Shortley phase included.
SHTNS_NORM: int = shtns.sht_orthonormal
#: Gauss–Legendre latitudes, longitude index contiguous: arrays are (nlat, nphi).
SHTNS_GRID_FLAGS: int = shtns.sht_gauss | shtns.SHT_PHI_CONTIGUOUS
#: SHTns (3.7.5) refuses grids with fewer latitudes than this.
MIN_NLAT: int = 32
#: Recorded for the reader and checked by a test (Y₁₁ < 0 at ϑ = π/2, φ = 0).
CONDON_SHORTLEY_PHASE: bool = True
