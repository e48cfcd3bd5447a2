"""The spectral Fokker–Planck solvers (docs/maths.md §8–§10)."""
