"""Phase spaces and functions on them: orbits, real spherical harmonics, spectral tails (docs/maths.md §1, §8)."""
