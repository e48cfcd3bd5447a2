"""The compiled kernels of fokker_planck (everything else is in pyproject.toml).

fokker_planck/native.py says what they are, how they are tested against their numpy
references, and what happens without them."""

from setuptools import Extension, setup

# optional: should the compiler fail, pip says so and the package keeps its numpy paths (tests/test_native.py
# then fails on purpose: CI must run the compiled kernels)
setup(ext_modules=[Extension("fokker_planck._native", ["fokker_planck/_native.c"], extra_compile_args=["-O3", "-std=c99", "-ffp-contract=off"], optional=True)])
