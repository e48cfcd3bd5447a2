"""Structure-preserving Monte Carlo of the Stratonovich SDEs (docs/maths.md §11)."""
