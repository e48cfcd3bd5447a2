"""The compiled kernels (fokker_planck/_native.c) against their numpy references.

* the extension is built (a failed build must not fall back in silence: CI installs it);
* grid synthesis, the real layout and the Gauss nodes equal the numpy versions (to round-off,
  exactly, and to an ulp of SHTns' nodes), and so do the ladder coefficients (exactly);
* the generator's entries between any set of basis functions equal the assembled matrix's for
  every kind of quadratic model (fields, couplings, anisotropic noise), and, on the parity block,
  the numpy path's summed blocks entry for entry (same pattern and order);
* the direct steady state with and without them agrees to round-off; the fresh path takes them
  (neither numpy assembly nor numpy synthesis is called);
* bad buffers are refused with ValueError, not read out of bounds.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck import basis, native, steady

from .test_fast_steady import MODELS

EPS = np.finfo(float).eps


def _clear_caches():
    basis._layout_arrays.cache_clear()
    basis.gauss_legendre_nodes.cache_clear()


@pytest.fixture
def to_numpy(monkeypatch):
    """The kernels first (also under FOKKER_PLANCK_NATIVE=0), then a switch to the numpy references for the rest
    of the test; the caches filled on either side are emptied at the start, at the switch and at the end."""
    monkeypatch.setattr(native, "USE", True)
    _clear_caches()

    def switch():
        _clear_caches()
        monkeypatch.setattr(native, "USE", False)

    yield switch
    _clear_caches()


def test_the_extension_is_built_and_used():
    assert native.AVAILABLE, "fokker_planck._native is not built here: pip install -e . compiles it (a C compiler is needed, as for shtns)"
    assert Path(native._native.__file__).resolve().parent == Path(native.__file__).resolve().parent  # this checkout's build
    assert native._native.API == native.API
    assert native.enabled() == (os.environ.get("FOKKER_PLANCK_NATIVE", "1") != "0")


@pytest.mark.parametrize("L", [2, 5, 16, 33, 64])
def test_grid_synthesis_equals_the_numpy_clenshaw(L, rng):
    b = basis.SphereBasis(lmax=L, extra_degree=2)
    for x in (rng.standard_normal(b.size), np.where(b.m % 2 == 0, rng.standard_normal(b.size), 0.0), np.zeros(b.size)):
        want = basis._grid_synthesis(x, L, b.cos_theta, b.nphi)
        got = native.grid_synthesis(x, L, b.cos_theta, b.nphi)
        # both sum L + 1 terms of a stable recurrence: a few ulps per degree of the largest value
        assert np.max(np.abs(got - want)) <= 4 * (L + 1) * EPS * max(np.max(np.abs(want)), 1e-300)


def test_grid_synthesis_on_an_odd_number_of_latitudes(rng):
    """The kernel adds two latitude rows at a time; an odd count (any cos ϑ, not only Gauss grids) ends on one."""
    L = 9
    for nlat, nphi in ((5, 19), (1, 8), (7, 21)):
        ct = np.sort(rng.uniform(-1, 1, nlat))[::-1].copy()
        x = rng.standard_normal((L + 1) ** 2)
        want = basis._grid_synthesis(x, L, ct, nphi)
        got = native.grid_synthesis(x, L, ct, nphi)
        assert got.shape == (nlat, nphi)
        assert np.max(np.abs(got - want)) <= 4 * (L + 1) * EPS * np.max(np.abs(want))


def _random_quadratic_models(rng, n):
    """Quadratic models with random zero patterns: fields, couplings, anisotropic noise, both dissipation forms."""
    for t in range(n):
        A = rng.standard_normal((3, 3)) * (rng.random((3, 3)) < 0.5)
        b = rng.standard_normal(3) * (rng.random(3) < 0.5)
        V = rng.standard_normal((3, 3)) * (rng.random((3, 3)) < 0.7) + np.eye(3) * (t % 2)
        yield fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=A + A.T, field=b), noise=fp.Noise(vectors=V),
                       dissipation=fp.Dissipation(0.4 * (t % 3), ["casimir", "noise-matched"][t % 2]), radius=1.0 + 0.5 * (t % 4))


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit (signed zeros too), NaN where the other is NaN (whatever its payload)."""
    x, y = (np.ascontiguousarray(v).view(np.float64) for v in (a, b))
    nan = np.isnan(x)
    return x.shape == y.shape and np.array_equal(nan, np.isnan(y)) and np.array_equal(x[~nan].view(np.int64), y[~nan].view(np.int64))


def test_ladder_coefficients_equal_the_python_sums(to_numpy, rng):
    """The same complex products summed in the same order over the same nonzero terms: the same bits, signed
    zeros included (an underflowing model), and the same non-finite values (an overflowing one, which the model's
    checks let through); C's own complex product would recover infinities that Python's leaves NaN."""
    tiny = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([1e-300, 2e-300, 3e-300])), noise=fp.Noise.isotropic(1.0),
                    dissipation=fp.Dissipation(0.5), radius=1e-75)
    huge = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([1e160] * 3)), noise=fp.Noise(vectors=[[1.0, -0.0, 2.0]] * 3),
                    dissipation=fp.Dissipation(0.5), radius=1e75)
    models = [m for m, _ in MODELS.values()] + list(_random_quadratic_models(rng, 60)) + [tiny, huge]
    got = [fp.FokkerPlanckOperator(m, lmax=3).ladder_coefficients() for m in models]
    assert not np.all(np.isfinite(got[-1]))  # (the overflowing model does overflow)
    to_numpy()
    for m, g in zip(models, got):
        want = fp.FokkerPlanckOperator(m, lmax=3).ladder_coefficients()
        assert g.shape == want.shape == (48,) and _same_bits(g, want)


def test_random_signs_equal_the_numpy_hash(to_numpy):
    sizes = [(0, 2), (1, 1), (7, 3), (273, 2), (5000, 4)]
    got = [steady.random_signs(n, d) for n, d in sizes]
    to_numpy()
    for (n, d), g in zip(sizes, got):
        want = steady.random_signs(n, d)
        assert g.shape == want.shape == (n, d) and np.array_equal(g, want)


@pytest.mark.parametrize("L", [0, 1, 2, 7, 32, 100])
def test_layout_equals_the_numpy_layout(L):
    for got, want in zip(native.layout(L), basis._layout_arrays_numpy(L)):
        assert got.dtype == want.dtype and np.array_equal(got, want)


@pytest.mark.parametrize("n", [32, 34, 54, 66, 112, 148, 258, 400, 1024])
def test_gauss_nodes_are_within_an_ulp_of_shtns(n):
    """Rounded from extended precision: within an ulp of SHTns' (correctly rounded) nodes; a near tie can split
    them (at n = 54 one node is 0.4988 ulp from SHTns' and 0.5012 from this one)."""
    nodes = native.gauss_nodes(n)
    assert np.max(np.abs(nodes - basis._gauss_legendre_nodes_numpy(n))) <= 2 * EPS
    b = basis.SphereBasis(lmax=n - 2, extra_degree=0)
    assert b.nlat == n
    ref = np.asarray(b._sh.cos_theta)
    assert np.all(np.abs(nodes - ref) <= np.spacing(np.abs(ref)))
    assert np.array_equal(nodes, -nodes[::-1])


def _block_inputs(op, order, nl):
    position = np.full(op.size, -1, dtype=np.int64)
    position[order] = np.arange(order.size)
    labels = [a[order] for a in (op.basis.l, op.basis.m, op.basis.part)]
    return op.ladder_coefficients(), op.model.noise.isotropic_sigma, labels, position, nl


@pytest.mark.parametrize("name", sorted(MODELS))
def test_generator_blocks_are_the_matrix_entries(name, rng):
    model, _ = MODELS[name]
    op = fp.FokkerPlanckOperator(model, lmax=11)
    want_full = op.matrix.toarray()
    for keep in (op.size, op.size // 2):
        order = rng.permutation(op.size)[:keep]
        nl = order.size // 3
        blocks = native.generator_blocks(op.lmax, *_block_inputs(op, order, nl))
        got = np.zeros((order.size,) * 2)
        for g, (r, c, v, shape) in enumerate(blocks):
            assert shape == ((nl if g < 2 else order.size - nl), (nl if g % 2 == 0 else order.size - nl))
            assert np.all(np.diff(r * shape[1] + c) > 0), "not in (row, column) order or duplicated"
            got[r + (nl if g >= 2 else 0), c + (nl if g % 2 else 0)] = v
        want = want_full[np.ix_(order, order)]
        # the same closed-form elements summed in another order
        assert np.max(np.abs(got - want)) <= 16 * EPS * np.max(np.abs(want))


def test_parity_blocks_equal_the_numpy_summed_blocks(paper_model):
    op = fp.FokkerPlanckOperator(paper_model, lmax=34)
    block = op.parity_block
    low = op.basis.l[block] <= 32
    order = np.concatenate([block[low], block[~low]])
    nl = int(np.count_nonzero(low))
    want = steady._summed_blocks(*op.block_entries(order), order.size, nl)
    got = native.generator_blocks(op.lmax, *_block_inputs(op, order, nl))
    for W, (r, c, v, shape) in zip(want, got):
        assert W.shape == shape and np.array_equal(W.rows, r) and np.array_equal(W.cols, c)
        assert np.max(np.abs(W.vals - v)) <= 16 * EPS * np.max(np.abs(W.vals))


@pytest.mark.parametrize("name", ["paper", "field along e1", "diagonal noise, noise-matched", "uniaxial magnet"])
def test_steady_state_with_and_without_the_kernels(name, to_numpy):
    model, _ = MODELS[name]
    with_native = fp.FokkerPlanckProblem(model, lmax=24).steady_state()
    to_numpy()
    without = fp.FokkerPlanckProblem(model, lmax=24).steady_state()
    assert with_native.converged == without.converged
    x, y = with_native.coefficients, without.coefficients
    assert np.max(np.abs(x - y)) <= 1e3 * EPS * np.max(np.abs(y))  # (a solve amplifies round-off by its conditioning)
    assert with_native.min_density == pytest.approx(without.min_density, rel=1e-12, abs=1e-14)
    for key in ("truncation_error", "rounding_sensitivity"):
        a, b = with_native.counters[key], without.counters[key]
        assert a == pytest.approx(b, rel=0.5, abs=1e-15)  # (estimates from random perturbations of round-off size)
    for key in ("factored_unknowns", "matrix_nnz", "lu_nnz"):
        assert with_native.counters[key] == without.counters[key]


@pytest.mark.skipif(not native.enabled(), reason="FOKKER_PLANCK_NATIVE=0: the numpy paths")
def test_the_fresh_steady_state_takes_the_compiled_paths(paper_model, monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("numpy path taken")

    monkeypatch.setattr(steady, "_summed_blocks", refuse)
    monkeypatch.setattr(basis, "_grid_synthesis", refuse)
    r = fp.FokkerPlanckProblem(paper_model, lmax=32).steady_state()
    assert r.converged and r.error_vs_exact < 1e-13


def test_bad_buffers_are_refused():
    with pytest.raises(ValueError, match="x"):
        native._native.grid_synthesis(np.zeros(3), 4, np.zeros(6), 12, np.empty((6, 12)))
    with pytest.raises(ValueError, match="out"):
        native._native.grid_synthesis(np.zeros(25), 4, np.zeros(6), 12, np.empty((5, 12)))
    with pytest.raises(ValueError, match="position"):
        native._native.generator_block(4, np.zeros(48, complex), 0, 0.5, np.zeros(2, np.int64), np.zeros(2, np.int64),
                                       np.zeros(2, np.int64), np.zeros(3, np.int64), 1)
    with pytest.raises(ValueError, match="col_m"):  # float labels: items of the wrong size are refused too
        native._native.generator_block(4, np.zeros(48, complex), 0, 0.5, np.zeros(2, np.int64), np.zeros(2, np.float32),
                                       np.zeros(2, np.int64), np.zeros(25, np.int64), 1)
    with pytest.raises(ValueError, match="nl"):
        native._native.generator_block(4, np.zeros(48, complex), 0, 0.5, np.zeros(2, np.int64), np.zeros(2, np.int64),
                                       np.zeros(2, np.int64), np.zeros(25, np.int64), 3)
    with pytest.raises(ValueError, match="not a basis function"):
        native._native.generator_block(4, np.zeros(48, complex), 0, 0.5, np.array([2, 5]), np.array([1, 1]),
                                       np.zeros(2, np.int64), np.zeros(25, np.int64), 1)
    with pytest.raises(ValueError, match="position"):
        native._native.generator_block(4, np.zeros(48, complex), 0, 0.5, np.array([2, 3]), np.array([1, 1]),
                                       np.zeros(2, np.int64), np.full(25, 2), 1)
    with pytest.raises(ValueError, match="even"):
        native._native.gauss_nodes(5, np.empty(5))
    with pytest.raises(ValueError, match="out"):
        native._native.random_signs(4, 2, np.empty(7))
    with pytest.raises(ValueError, match="draws = -1"):
        native._native.random_signs(4, -1, np.empty(0))
    with pytest.raises(ValueError, match="W2"):
        native._native.ladder(1.0, np.zeros(3), np.zeros((3, 3)), np.zeros(26), np.zeros((3, 3)), np.empty(48, complex))
    with pytest.raises(ValueError, match="out"):
        native._native.ladder(1.0, np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3, 3)), np.zeros((3, 3)), np.empty(48))
    with pytest.raises(ValueError, match="shapes"):
        native.ladder_coefficients(1.0, np.zeros(3), np.zeros((3, 3)), np.zeros((3, 9)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="shapes"):
        native.generator_blocks(4, np.zeros(47, complex), 0.5, [np.zeros(2, np.int64)] * 3, np.zeros(25, np.int64), 1)


def test_the_general_drift_pattern_does_not_hang_on_an_ulp_of_the_fitting_grid(to_numpy):
    """The compiled Gauss nodes are SHTns' (the numpy ones differ by an ulp at some nodes); the least-squares
    fit of ω (cubic anisotropy, a degree-4 h) must give the same coupling pattern on both grids, or the
    symmetry sectors read off it (magnets' periodic states) depend on round-off."""
    from fokker_planck import magnets as mg

    def pattern():
        kT = mg.BOLTZMANN * 300.0
        V = 3.0 * kT / 1e4  # a 3 kT barrier, B₀ of 1 kT along e₃ (the case of test_review_findings' periodic states)
        magnet = mg.Magnet(anisotropy=mg.CubicAnisotropy(k1=1e4), volume=V, saturation_magnetisation=4.8e5, temperature=300.0,
                           damping=0.5, field=np.array([0.0, 0.0, kT / (4.8e5 * V)]))
        op = mg.MagnetProblem(magnet, lmax=8).problem.operator
        M = op.matrix.tocsr()
        M.sort_indices()
        return M

    with_native = pattern()
    to_numpy()
    without = pattern()
    assert with_native.nnz == without.nnz
    assert np.array_equal(with_native.indptr, without.indptr) and np.array_equal(with_native.indices, without.indices)
    assert np.max(np.abs(with_native.data - without.data)) <= 1e-12 * np.max(np.abs(without.data))



@pytest.mark.parametrize("D", [1, 2, 7, 31, 64])
def test_gibbs_sum_equals_the_numpy_rule(D, rng):
    from fokker_planck.measures import _polynomial_rule

    for _ in range(3):
        A = rng.standard_normal((3, 3))
        A = A + A.T
        b = rng.standard_normal(3)
        beta, c = float(rng.uniform(0.1, 3.0)), float(rng.uniform(0.5, 2.0))
        h = fp.QuadraticHamiltonian(matrix=A, field=b)
        pts, wts = _polynomial_rule(D, c)
        u = np.exp(-beta * (h.value(pts) + 1.0))
        want = float(np.sum(wts * u))
        got = native.gibbs_sum(A, b, beta, -1.0, c, D)
        # sums of (D + 1)² positive terms in another order, and h and the nodes to round-off (β|h| ≲ 20)
        assert abs(got - want) <= 64 * EPS * (1 + beta * float(np.max(np.abs(h.value(pts))))) * float(np.sum(wts * u))


def test_the_gibbs_normaliser_with_and_without_the_kernels(to_numpy, monkeypatch):
    from fokker_planck.measures import GibbsDensity

    h = fp.QuadraticHamiltonian(matrix=np.diag([1.0, 0.5, 1 / 3]), field=[0.1, 0.0, -0.2])
    calls = []
    kernel = native.gibbs_sum
    monkeypatch.setattr(native, "gibbs_sum", lambda *a: calls.append(a) or kernel(*a))
    with_native = GibbsDensity(hamiltonian=h, beta=4.0, radius=1.3)
    log_z, how = with_native.log_z, with_native.describe()["normaliser"]  # (computed here, with the kernel: a cached property)
    assert len(calls) == 1
    to_numpy()
    without = GibbsDensity(hamiltonian=h, beta=4.0, radius=1.3)
    assert without.describe()["normaliser"] == how and len(calls) == 1
    assert log_z == pytest.approx(without.log_z, abs=16 * EPS)


def test_gibbs_values_equal_the_numpy_formula(to_numpy, rng):
    from fokker_planck.measures import GibbsDensity

    h = fp.QuadraticHamiltonian(matrix=[[1.0, 0.2, 0.0], [0.2, 0.5, -0.1], [0.0, -0.1, 1 / 3]], field=[0.1, 0.0, -0.2])
    law = GibbsDensity(hamiltonian=h, beta=6.0, radius=1.3)
    P = rng.standard_normal((4, 5, 3))
    P *= 1.3 / np.linalg.norm(P, axis=-1, keepdims=True)
    got, one = law(P), law(P[0, 0])
    to_numpy()
    want, want_one = law(P), law(P[0, 0])
    assert type(one) is type(want_one) and one == pytest.approx(want_one, rel=1e-14)
    assert got.shape == want.shape == (4, 5)
    # exp of β·h to round-off: β|h| ulps
    assert np.max(np.abs(got - want) / want) <= 16 * EPS * (1 + 6.0 * float(np.max(np.abs(h.value(P)))))
    with pytest.raises(ValueError, match="shape"):
        native.gibbs_values(h.matrix, h.field, 1.0, 0.0, 0.0, np.zeros((4, 2)))


def test_band_order_equals_lexsort_and_the_bandwidths(rng):
    lab = basis.SpectralLayout(12).arrays
    for _ in range(3):
        pick = np.sort(rng.permutation(lab[0].size)[:100])
        l, m, part = (np.asarray(a)[pick] for a in lab)
        rows, cols = rng.integers(0, 100, 700), rng.integers(0, 100, 700)
        perm, inv, kl, ku = native.band_order(rows, cols, l, m, part)
        want = np.lexsort((part, l, m))
        assert np.array_equal(perm, want) and np.array_equal(inv[perm], np.arange(100))
        d = inv[rows] - inv[cols]
        assert (kl, ku) == (max(int(d.max()), 0), max(int(-d.min()), 0))
    with pytest.raises(ValueError, match="outside"):
        native.band_order(np.array([0, 5]), np.array([0, 1]), l[:3], m[:3], part[:3])
    with pytest.raises(ValueError, match="same labels"):
        native.band_order(np.array([0]), np.array([0]), np.array([2, 2]), np.array([1, 1]), np.array([0, 0]))
    with pytest.raises(ValueError, match="labels"):
        native.band_order(np.array([0]), np.array([0]), np.array([2, 2]), np.array([-1, 1]), np.array([0, 0]))


def test_bad_input_of_the_kernels_is_refused_before_any_memory_is_touched():
    """Sizes that would overflow (L = 2³¹ - 1: (L + 1)² wraps), a huge degree, negative degrees, items of another
    kind (float64 where int64 is expected and back): ValueError naming the argument, no crash."""
    ints, floats = np.zeros(4, np.int64), np.zeros(4)
    with pytest.raises(ValueError, match="degree"):
        native._native.layout(2**31 - 1, ints, ints, ints)
    with pytest.raises(ValueError, match="degree"):
        native._native.layout(-3, ints, ints, ints)
    with pytest.raises(ValueError, match="degree"):
        native._native.grid_synthesis(np.zeros(1 << 16), 2**61 - 1, np.array([0.5]), 4, np.empty((1, 4)))
    with pytest.raises(ValueError, match="nphi"):
        native._native.grid_synthesis(np.zeros(25), 4, np.zeros(6), 0, np.empty((6, 1)))
    with pytest.raises(ValueError, match="degree"):
        native._native.generator_block(2**31 - 1, np.zeros(48, complex), 0, 0.5, ints[:2], ints[:2], ints[:2], np.full(1000, -1), 0)
    with pytest.raises(ValueError, match="D must be"):
        native._native.gibbs_sum(np.eye(3).ravel(), np.zeros(3), 1.0, 0.0, 1.0, 2**62)
    with pytest.raises(ValueError, match="degree"):
        native.gibbs_sum(np.eye(3), np.zeros(3), 1.0, 0.0, 1.0, 10**6)
    with pytest.raises(ValueError, match="gauss_nodes"):
        native._native.gauss_nodes(2**40, np.empty(2))
    with pytest.raises(ValueError, match="int64"):
        native._native.layout(1, floats, ints, ints)
    with pytest.raises(ValueError, match="float64"):
        native._native.gauss_nodes(4, ints)
    with pytest.raises(ValueError, match="complex128"):
        native._native.generator_block(1, np.zeros(48, np.longdouble), 0, 0.5, ints[:1], ints[:1], ints[:1], np.full(4, -1), 0)


def test_the_superlu_path_of_the_parity_block(monkeypatch):
    """Above BAND_WORK_LIMIT the parity block is factored by SuperLU (before the fix: AttributeError, scipy's
    SuperLU takes no new attribute); the same steady state as the band LU's."""
    model, _ = MODELS["field along e1"]
    band = fp.FokkerPlanckProblem(model, lmax=28).steady_state()
    monkeypatch.setattr(steady, "BAND_WORK_LIMIT", 0)
    superlu = fp.FokkerPlanckProblem(model, lmax=28).steady_state()
    assert band.converged and superlu.converged
    assert superlu.counters["lu_nnz"] > 0 and superlu.counters["factored_unknowns"] == band.counters["factored_unknowns"]
    assert np.max(np.abs(superlu.coefficients - band.coefficients)) <= 1e3 * EPS * np.max(np.abs(band.coefficients))
