"""Shared fixtures.  Monte Carlo tests draw their seed from FOKKER_PLANCK_SEED when it is set,
so that a failure can be re-run with other seeds to tell chance from a bug."""

from __future__ import annotations

import os

import numpy as np
import pytest

import fokker_planck as fp


def mc_seed(default: int) -> int:
    """The seed of a Monte Carlo test: FOKKER_PLANCK_SEED overrides the test's own default."""
    env = os.environ.get("FOKKER_PLANCK_SEED")
    return int(env) if env else default


@pytest.fixture
def paper_model() -> fp.Model:
    """The paper's rigid body: I = (1, 2, 3), c = 1, isotropic σ = 0.5, Casimir θ = 0.5."""
    return fp.Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.0]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(mc_seed(12345))
