"""Magnetic nanoparticles in SI units: Brown's equation (docs/maths.md §15)."""
