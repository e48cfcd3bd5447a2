"""The stochastic Lie–Poisson systems: models, their invariant laws, the registry of system kinds (docs/maths.md §3–§7, §14)."""
