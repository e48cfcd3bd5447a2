"""Lyapunov exponents, tangent dynamics and the kicked body (docs/maths.md §13)."""
