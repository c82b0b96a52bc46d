"""The fast paths compute what the plain ones do: batched 4x4 LU, workspace, task executor.

No timings are asserted here: performance is measured by ``bayeslat bench``.
"""

import math
import sys

import numpy as np
import pytest

from bayeslat import bench
from bayeslat.aircraft import load_aircraft
from bayeslat.errors import BayeslatError
from bayeslat.aero.transforms import unsteady_terms
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.model.linalg import BatchLU, batch_solve
from bayeslat.model.lateral import LateralModel
from bayeslat.model.parameters import Parameter
from bayeslat.model.pieces import Piece
from bayeslat.paper.executor import blas_threads, openblas_controls, run_tasks
from bayeslat.paper.experiments import estimate, estimate_tasks


# ----------------------------------------------------------------------------- 4x4 solve
def _complex(rng, shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def _conditioned(rng, batch, cond):
    """Random complex matrices with singular values spread log-uniformly up to ``cond``."""
    q1, _ = np.linalg.qr(_complex(rng, batch + (4, 4)))
    q2, _ = np.linalg.qr(_complex(rng, batch + (4, 4)))
    sv = np.logspace(0, -math.log10(cond), 4)
    return (q1 * sv[..., None, :]) @ q2.conj().swapaxes(-1, -2)


@pytest.mark.parametrize("batch", [(), (7,), (3, 5), (2, 1, 6)])
@pytest.mark.parametrize("k", [1, 3])
def test_batch_solve_equals_numpy_on_well_conditioned_matrices(batch, k):
    rng = np.random.default_rng(len(batch) + 10 * k)
    A = _complex(rng, batch + (4, 4)) + 3 * np.eye(4)
    b = _complex(rng, batch + (4, k))
    x = batch_solve(A, b)
    assert x.shape == b.shape
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=0)


@pytest.mark.parametrize("cond", [1e3, 1e8, 1e12])
def test_batch_solve_on_ill_conditioned_matrices_is_backward_stable(cond):
    rng = np.random.default_rng(int(math.log10(cond)))
    A = _conditioned(rng, (500,), cond)
    b = _complex(rng, (500, 4, 2))
    x, ref = batch_solve(A, b), np.linalg.solve(A, b)
    eps = np.finfo(float).eps
    # both are backward stable: residual ~ eps |A| |x| (partial pivoting, as LAPACK)
    for sol in (x, ref):
        resid = np.linalg.norm(A @ sol - b, axis=-2)
        scale = np.linalg.norm(A, ord=2, axis=(-2, -1))[:, None] * np.linalg.norm(sol, axis=-2)
        assert np.max(resid / scale) < 100 * eps
    # and agree to the accuracy the condition number allows
    err = np.linalg.norm(x - ref, axis=-2) / np.linalg.norm(ref, axis=-2)
    assert np.max(err) < 100 * eps * cond


def test_batch_solve_pivots_zero_and_tiny_diagonals():
    rng = np.random.default_rng(3)
    perms = [np.eye(4)[list(p)] for p in ((1, 0, 3, 2), (3, 2, 1, 0), (2, 3, 0, 1), (1, 2, 3, 0))]
    A = np.stack([P * (1 + _complex(rng, (4, 1))) for P in perms])      # zero diagonals
    A[1, 0, 0] = 1e-300                                                  # and a tiny one
    b = _complex(rng, (4, 4, 1))
    np.testing.assert_allclose(batch_solve(A, b), np.linalg.solve(A, b), rtol=1e-12)


def test_batch_lu_serves_extra_right_hand_side_axes():
    """One factorisation per matrix, right-hand sides with a leading parameter axis."""
    rng = np.random.default_rng(4)
    A = _complex(rng, (6, 4, 4)) + 2 * np.eye(4)
    rhs = _complex(rng, (5, 6, 4, 1))                    # (parameters, batch, 4, 1)
    lu = BatchLU(A)
    np.testing.assert_allclose(lu.solve(rhs), np.linalg.solve(A[None], rhs), rtol=1e-12)
    rows = lu.solve_rows([rhs[..., i, 0] for i in range(4)])
    np.testing.assert_allclose(np.stack(rows, -1), np.linalg.solve(A[None], rhs)[..., 0],
                               rtol=1e-12)


def test_exactly_singular_matrix_gives_non_finite_values_not_an_error():
    A = np.stack([np.eye(4), np.zeros((4, 4))]).astype(complex)
    x = batch_solve(A, np.ones((2, 4, 1), complex))
    np.testing.assert_array_equal(x[0], np.ones((4, 1)))
    assert not np.all(np.isfinite(x[1]))


# ----------------------------------------------------------------------------- workspace
def _reference_workspace(model, theta, omega):
    """A, B, C, Cd, D of the lateral equations (the paper's Eqs. 15-16, with k1..k11 of the
    aircraft's constants) assembled densely, entry by entry."""
    k, d = model.constants, model.parameter_set.full(theta)
    names = model.parameter_set.names
    nb, nw = d.shape[0], omega.size
    val = {n: d[:, names.index(n)][:, None] for n in names}
    rate = k.b / (2 * k.U)
    Cx = np.zeros((nb, nw, 3, 4), complex)
    Cu = np.zeros((nb, nw, 3, 2), complex)
    for row, c in enumerate(("Cy", "Cl", "Cn")):
        Cx[:, :, row, 0] = val[c + "b"]
        Cx[:, :, row, 1] = rate * val[c + "p"]
        Cx[:, :, row, 2] = rate * val[c + "r"]
        Cu[:, :, row, 0] = val[c + "dr"]
        Cu[:, :, row, 1] = val[c + "da"]
    if model.case in ("I", "II"):
        P1, P2, P3 = unsteady_terms(model.forms, model.aircraft.a_v, model.aircraft.a_t, omega,
                                    case=model.case)
        Cx[:, :, :, 0] += np.stack([k.k8 * P1, k.k10 * P1, -k.k11 * P1], -1)
        Cu[:, :, :, 1] += np.stack([-k.k8 * P2, -k.k10 * P2 - k.k9 * P3, k.k11 * P2], -1)
    s = 1j * omega[None, :, None, None]
    M = np.array([[1, 0, 0, 0], [0, 1, -k.Ixz / k.Ix, 0], [0, -k.Ixz / k.Iz, 1, 0], [0, 0, 0, 1]])
    F = np.array([[0, math.sin(k.alpha0), -math.cos(k.alpha0), k.g * math.cos(k.theta0) / k.U],
                  [0, 0, 0, 0], [0, 0, 0, 0], [0, 1, math.tan(k.theta0), 0]])
    Q = np.array([k.qbar * k.S / (k.mass * k.U), k.qbar * k.S * k.b / k.Ix,
                  k.qbar * k.S * k.b / k.Iz])[:, None]
    A = s * M - F + np.zeros((nb, nw, 4, 4))
    A[:, :, :3] -= Q * Cx
    B = np.zeros((nb, nw, 4, 2), complex)
    B[:, :, :3] = Q * Cu
    C = np.zeros((nb, nw, 5, 4), complex)
    C[:, :, :4] = np.eye(4)
    Cd = np.zeros_like(C)
    D = np.zeros((nb, nw, 5, 2), complex)
    gain = k.qbar * k.S / (k.mass * k.g)
    if model.ay == "side_force":
        C[:, :, 4] = gain * Cx[:, :, 0]
        D[:, :, 4] = gain * Cu[:, :, 0]
    else:
        C[:, :, 4] = [0, -k.U / k.g * math.sin(k.alpha0), k.U / k.g * math.cos(k.alpha0),
                      -math.cos(k.theta0)]
        Cd[:, :, 4, 0] = k.U / k.g
    return {"Cx": Cx, "Cu": Cu, "A": A, "B": B, "C": C, "Cd": Cd, "D": D}, M


def _dense_output(ref, M, omega, U, Dx):
    s = 1j * omega[None, :, None, None]
    X = np.linalg.solve(ref["A"], ref["B"] @ U[..., None] - M @ Dx[..., None])
    Y = (ref["C"] + s * ref["Cd"]) @ X + ref["Cd"] @ Dx[..., None] + ref["D"] @ U[..., None]
    return Y[..., 0]


MODELS = [("navion-sweep30", "I", "side_force", {}),
          ("navion-sweep30", "II", "kinematic", {}),
          ("navion", "III", "kinematic", {"alpha0": 0.05, "theta0": 0.03, "Ixz": 50.0}),
          ("navion-sweep30", "I", "side_force", {"alpha0": 0.05, "theta0": 0.03, "Ixz": 50.0})]


@pytest.mark.parametrize("name, case, ay, changes", MODELS)
def test_workspace_and_spectra_match_a_dense_reference(name, case, ay, changes):
    ac = load_aircraft(name)
    if changes:
        ac = ac.with_values(**changes)
    model = LateralModel(ac, case, ay=ay)
    rng = np.random.default_rng(7)
    omega = np.linspace(0.05, 12.0, 41)
    theta = model.theta0 * (1 + 0.1 * rng.standard_normal((6, model.theta0.size)))
    ref, M = _reference_workspace(model, theta, omega)
    ws = model.matrices(theta, omega)
    for key in ("A", "B", "C", "Cd", "D"):
        np.testing.assert_allclose(getattr(ws, key), ref[key], rtol=1e-14, atol=1e-14,
                                   err_msg=key)
    U = _complex(rng, (41, 2))
    Dx = 0.01 * _complex(rng, (41, 4))
    expected = _dense_output(ref, M, omega, U, np.broadcast_to(Dx, (6, 41, 4)))
    np.testing.assert_allclose(model.response(theta, omega, U, Dx), expected, rtol=1e-11,
                               atol=1e-13 * np.max(np.abs(expected)))
    H = model.predict(theta, omega)
    Hd = _dense_output(ref, M, omega, np.eye(2)[:, None, None, :],
                       np.zeros((2, 6, 41, 4)))            # one input at a time
    np.testing.assert_allclose(H, np.moveaxis(Hd, 0, -1), rtol=1e-11,
                               atol=1e-13 * np.max(np.abs(H)))


def test_jacobian_workspace_tangents_are_exact_and_constant_for_derivatives():
    model = LateralModel("navion-sweep30", "I")
    omega = np.linspace(0.1, 8.0, 13)
    ws = model.state_equation(model.theta0, omega)
    k = model.constants
    rate = k.b / (2 * k.U)
    names = model.param_names
    for i, name in enumerate(names):
        row = ("Cy", "Cl", "Cn").index(name[:2])
        expected_x = np.zeros((3, 4))
        expected_u = np.zeros((3, 2))
        if name[2:] in ("b", "p", "r"):
            expected_x[row, "bpr".index(name[2:])] = 1.0 if name[2:] == "b" else rate
        else:
            expected_u[row, ("dr", "da").index(name[2:])] = 1.0
        np.testing.assert_array_equal(ws.dCx[i], np.broadcast_to(expected_x, (13, 3, 4)))
        np.testing.assert_array_equal(ws.dCu[i], np.broadcast_to(expected_u, (13, 3, 2)))


class _GainAndLead(Piece):
    """A test system piece: gain (1 + g) on the roll-rate row of C and a lead on beta."""

    name, stage = "gain_and_lead", "system"

    @property
    def parameters(self):
        return (Parameter("gain_and_lead.g", 0.1), Parameter("gain_and_lead.lead", 0.02))

    def apply(self, ws, values, columns, model):
        ws.C[:, :, 1, 1] *= (1 + values[:, 0])[:, None]
        ws.Cd[:, :, 0, 0] += values[:, 1:2]
        if ws.jacobian:
            if columns[0] >= 0:
                ws.dC[:, columns[0], :, 1, 1] += 1.0
            if columns[1] >= 0:
                ws.dCd[:, columns[1], :, 0, 0] += 1.0


def _spectra(model, omega, rng, duration=30.0, natural=True):
    U = 0.01 * _complex(rng, (omega.size, 2))
    Z = model.response(model.theta0, omega, U, None)
    Z = Z * (1 + 0.02 * rng.standard_normal(Z.shape))
    return FrequencyData(omega=omega, Z=Z, U=U, duration=duration, natural=natural,
                         detrended=False, x_start=np.full(4, 0.01), x_end=np.full(4, -0.02),
                         band=(omega[0], omega[-1]))


@pytest.mark.parametrize("with_piece", [False, True])
@pytest.mark.parametrize("boundary", ["delta", "ends", "none"])
def test_likelihood_matches_dense_reference_and_sensitivities(with_piece, boundary):
    model = LateralModel("navion-sweep30", "I")
    if with_piece:
        model = model.with_pieces(_GainAndLead())
    rng = np.random.default_rng(11)
    omega = 2 * math.pi * np.arange(1, 40) / 30.0
    L = Likelihood(model, _spectra(model, omega, rng), boundary=boundary, noise="full")
    dense = bench.NumpySolveLikelihood(model, L.data, boundary=boundary, noise="full")
    batch = L.theta0 + 1e-3 * rng.standard_normal((9, L.n))
    v, v_ref = L.residuals(batch), dense.residuals(batch)
    np.testing.assert_allclose(v, v_ref, rtol=1e-11, atol=1e-12 * np.max(np.abs(v_ref)))
    S = L.noise_covariance(v[0])
    np.testing.assert_allclose(L.loglike(batch, S), dense.loglike(batch, S), rtol=1e-11)
    r, J = L.residuals_and_jacobian(batch[0])
    r_ref = dense.residuals(batch[0])
    np.testing.assert_allclose(r, r_ref, rtol=1e-11, atol=1e-12 * np.max(np.abs(r_ref)))
    h = 1e-6
    for i in range(L.n):
        e = np.zeros(L.n)
        e[i] = h
        fd = -(L.residuals(batch[0] + e) - L.residuals(batch[0] - e)) / (2 * h)
        assert np.max(np.abs(fd - J[..., i])) <= 1e-6 * np.max(np.abs(J[..., i])), L.names[i]


def test_batched_residuals_in_blocks_equal_single_evaluations(monkeypatch):
    import bayeslat.inference.likelihood as likelihood_module

    model = LateralModel("navion-sweep30", "I")
    rng = np.random.default_rng(5)
    L = Likelihood(model, _spectra(model, np.linspace(0.2, 9.0, 30), rng, natural=False))
    batch = L.theta0 + 1e-3 * rng.standard_normal((7, L.n))
    whole = L.residuals(batch)
    monkeypatch.setattr(likelihood_module, "_BLOCK_POINTS", 60)       # blocks of 2 walkers
    np.testing.assert_array_equal(L.residuals(batch), whole)
    np.testing.assert_array_equal(np.stack([L.residuals(t) for t in batch]), whole)


def test_benchmark_loop_baseline_is_the_same_model():
    model = LateralModel("navion-sweep30", "I")
    rng = np.random.default_rng(2)
    omega = 2 * math.pi * np.arange(1, 12) / 30.0
    for boundary in ("delta", "ends"):
        L = Likelihood(model, _spectra(model, omega, rng), boundary=boundary)
        batch = L.theta0 + 1e-3 * rng.standard_normal((3, L.n))
        S = L.noise_covariance(L.residuals(L.theta0))
        expected = L.loglike(batch, S)
        for grid_workspace in (False, True):
            got = bench.loop_loglike(L, batch, S, grid_workspace=grid_workspace)
            np.testing.assert_allclose(got, expected, rtol=1e-12)


# ----------------------------------------------------------------------------- executor
TASKS = estimate_tasks(("II", "III"), (1, 2, 3, 4), aircraft="navion", truth_case="III",
                       duration=30.0, band=(0.2, 10.0))


@pytest.fixture(scope="module")
def serial():
    return run_tasks(estimate, TASKS, processes=1)


def _assert_identical(a, b):
    assert len(a) == len(b) == len(TASKS)
    for x, y in zip(a, b):
        assert x.names == y.names
        np.testing.assert_array_equal(x.values, y.values)
        np.testing.assert_array_equal(x.crb, y.crb)
        assert x.iterations == y.iterations


def test_tasks_carry_their_seeds_and_order(serial):
    order = [(s, c) for s in (1, 2, 3, 4) for c in ("II", "III")]
    assert [(t.seed, t.case) for t in TASKS] == order
    assert all(r.converged for r in serial)
    # different seeds, different noise: no shared random state
    assert len({tuple(r.values) for r in serial}) == len(TASKS)


def test_process_pool_equals_serial(serial):
    _assert_identical(run_tasks(estimate, TASKS, processes=2), serial)


def test_dask_local_cluster_equals_serial(serial):
    pytest.importorskip("distributed")
    _assert_identical(run_tasks(estimate, TASKS, dask_workers=2), serial)


def test_executor_refuses_contradictory_options_and_explains_missing_dask(monkeypatch):
    with pytest.raises(BayeslatError, match="not both"):
        run_tasks(estimate, TASKS, scheduler="tcp://127.0.0.1:1", dask_workers=2)
    with pytest.raises(BayeslatError, match="processes"):
        run_tasks(estimate, TASKS, dask_workers=2, processes=2)
    with pytest.raises(BayeslatError, match="positive integer"):
        run_tasks(estimate, TASKS, processes=0)
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(BayeslatError, match=r"pip install 'bayeslat\[dask\]'"):
        run_tasks(estimate, TASKS, dask_workers=2)


def _second_fails(task):
    if task == 2:
        raise ValueError("bad 2")
    return task


def test_task_errors_name_the_task():
    with pytest.raises(ValueError, match="bad 2") as info:
        run_tasks(_second_fails, [1, 2], processes=1)
    assert any("task 1" in note for note in info.value.__notes__)


def test_blas_threads_are_restored():
    # the session runs BLAS at one thread (conftest): start from two, so that restoring
    # is not the same as leaving the count at one
    controls = openblas_controls()
    session = [get() for get, _ in controls]
    for _, set_ in controls:
        set_(2)
    try:
        before = [get() for get, _ in controls]
        assert before == [2] * len(controls)
        with blas_threads(1):
            assert all(get() == 1 for get, _ in controls)
        assert [get() for get, _ in controls] == before
    finally:
        for count, (_, set_) in zip(session, controls):
            set_(count)
