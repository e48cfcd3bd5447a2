"""The Galerkin generator on the sphere S²_c of so(3) and its solvers (docs/maths.md §8–§10)."""
