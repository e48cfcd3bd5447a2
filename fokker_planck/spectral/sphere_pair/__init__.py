"""The generator on S²_{r₊} × S²_{r₋} of so(4) and its Krylov solvers (docs/maths.md §14)."""
