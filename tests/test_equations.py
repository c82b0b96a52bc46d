"""The reduced solve (phi eliminated through its kinematic row, a 3 x 3 factorisation with a
Cramer 2 x 2 tail) against numpy's dense 4 x 4 solve, and the choice between the reduced and
the general path (the phi row is checked, not assumed)."""

import math

import numpy as np
import pytest

from bayeslat.bench import CASE_I
from bayeslat.model.effects import make_effect
from bayeslat.model.equations import CoefficientEquations, DenseEquations, state_equations
from bayeslat.model.lateral import LateralModel
from bayeslat.model.linalg import BatchLU, ReducedLU
from bayeslat.model.parameters import Parameter
from bayeslat.model.pieces import Piece
from bayeslat.names import DISTURBANCES


def _complex(rng, shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


# ----------------------------------------------------------------------------- linalg
@pytest.mark.parametrize("extra", [(), (5,)])
def test_reduced_lu_equals_numpy_on_random_systems_with_a_constant_last_row(extra):
    rng = np.random.default_rng(21)
    batch = (6, 9)
    omega = np.linspace(0.05, 12.0, batch[1])
    d = 1j * omega                                       # the last row's own entry
    last_row = (0.0, -1.0, -0.37)                        # beta, p, r: 0, -1, -tan(theta0)
    lead = _complex(rng, (3, 3) + batch) + 2 * np.eye(3)[:, :, None, None]
    # the last column as arrays, a number and a known zero
    last_column = [_complex(rng, batch), 0.8, 0.0]
    A = np.zeros(batch + (4, 4), complex)
    A[..., :3, :3] = np.moveaxis(lead, (0, 1), (-2, -1))
    for i, a in enumerate(last_column):
        A[..., i, 3] = a
    A[..., 3, :3] = last_row
    A[..., 3, 3] = d
    b = _complex(rng, extra + batch + (4,))
    x = ReducedLU(lead.copy(), last_column, last_row, 1 / d).solve_rows(list(np.moveaxis(b, -1, 0)))
    expected = np.linalg.solve(A, b[..., None])[..., 0]
    np.testing.assert_allclose(np.moveaxis(x, 0, -1), expected, rtol=1e-12, atol=0)


def test_cramer_tail_equals_numpy_and_keeps_the_forward_error_of_a_stable_solve():
    rng = np.random.default_rng(22)
    A = _complex(rng, (40, 3, 3)) + 3 * np.eye(3)
    b = _complex(rng, (40, 3, 2))
    x = BatchLU(A, cramer_tail=True).solve(b)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=0)
    eps = np.finfo(float).eps
    for cond in (1e4, 1e10):
        q1, _ = np.linalg.qr(_complex(rng, (200, 3, 3)))
        q2, _ = np.linalg.qr(_complex(rng, (200, 3, 3)))
        sv = np.logspace(0, -math.log10(cond), 3)
        A = (q1 * sv[..., None, :]) @ q2.conj().swapaxes(-1, -2)
        b = _complex(rng, (200, 3, 1))
        x, ref = BatchLU(A, cramer_tail=True).solve(b), np.linalg.solve(A, b)
        err = np.linalg.norm(x - ref, axis=-2) / np.linalg.norm(ref, axis=-2)
        assert np.max(err) < 100 * eps * cond


def test_cramer_tail_pivots_the_steps_before_it():
    rng = np.random.default_rng(23)
    A = _complex(rng, (30, 3, 3))
    A[:, 0, 0] = 0.0                                    # no first step without a row swap
    b = _complex(rng, (30, 3, 1))
    np.testing.assert_allclose(BatchLU(A, cramer_tail=True).solve(b), np.linalg.solve(A, b),
                               rtol=1e-10, atol=1e-12)


# ----------------------------------------------------------------------------- the models
def _random_model(name, case, ay, rng, spread):
    """A model whose derivatives are the airplane's times random factors up to ``spread``."""
    model = LateralModel(name, case, ay=ay)
    values = model.theta0 * rng.uniform(1 - spread, 1 + spread, model.theta0.size)
    return model.with_parameters(**dict(zip(model.param_names, values)))


MODELS = [("navion-sweep30", "I", "side_force", {}),
          ("navion", "III", "kinematic", {}),
          ("navion-sweep30", "II", "side_force", {"alpha0": 0.06, "theta0": 0.08, "Ixz": 60.0})]


def _dense_states(model, theta, omega, U, Dx):
    """X = A^-1 (B U - M Dx) by numpy from the dense matrices."""
    ss = model.matrices(theta, omega)
    rhs = ss.B @ U[None, :, :, None] - model.M @ Dx[..., None]
    return np.linalg.solve(ss.A, rhs)[..., 0]


@pytest.mark.parametrize("name, case, ay, changes", MODELS)
@pytest.mark.parametrize("spread", [0.0, 0.5, 1.5])
def test_reduced_solve_of_the_models_equals_numpy_on_the_full_system(name, case, ay, changes,
                                                                     spread):
    rng = np.random.default_rng(int(10 * spread) + len(changes))
    model = _random_model(name, case, ay, rng, spread)
    if changes:
        model = model.at_condition(model.aircraft.with_values(**changes))
    omega = np.linspace(0.02, 15.0, 37)
    theta = model.theta0 * (1 + 0.2 * rng.standard_normal((5, model.theta0.size)))
    ws, _ = model._workspace(theta, omega, False)
    assert isinstance(state_equations(ws).lu, ReducedLU)
    U = _complex(rng, (omega.size, 2))
    Dx = 0.01 * _complex(rng, (5, omega.size, 4))
    X = model.response(theta, omega, U, Dx)[..., :4]        # rows beta..phi are the states
    expected = _dense_states(model, theta, omega, U, Dx)
    np.testing.assert_allclose(X, expected, rtol=1e-12, atol=1e-13 * np.abs(expected).max())


def test_a_zero_frequency_takes_the_full_factorisation():
    model = LateralModel("navion-sweep30", "I")
    omega = np.array([0.0, 0.4, 2.0])
    rng = np.random.default_rng(3)
    theta = model.theta0 * (1 + 0.1 * rng.standard_normal((2, model.theta0.size)))
    ws, _ = model._workspace(theta, omega, False)
    assert isinstance(state_equations(ws).lu, BatchLU)
    U = _complex(rng, (3, 2))
    Dx = 0.01 * _complex(rng, (2, 3, 4))
    np.testing.assert_allclose(model.response(theta, omega, U, Dx)[..., :4],
                               _dense_states(model, theta, omega, U, Dx), rtol=1e-12)


class _RollCoupling(Piece):
    """A test system piece that puts k * beta into the roll-angle row of A: the phi row is
    then not the kinematic row, and the solve must not eliminate phi through it."""

    name, stage = "roll_coupling", "system"

    @property
    def parameters(self):
        return (Parameter("roll_coupling.k", 0.3),)

    def apply(self, ws, values, columns, model):
        ws.A[:, :, 3, 0] += values[:, :1]
        if ws.jacobian and columns[0] >= 0:
            ws.dA[:, columns[0], :, 3, 0] += 1.0


def test_the_phi_row_is_checked_in_the_dense_form():
    rng = np.random.default_rng(4)
    omega = np.linspace(0.1, 9.0, 23)
    U = _complex(rng, (omega.size, 2))
    Dx = 0.01 * _complex(rng, (3, omega.size, 4))
    base = LateralModel("navion-sweep30", "I")
    for piece, reduced in ((make_effect("sensor_delay:p", base.aircraft), True),
                           (_RollCoupling(), False)):
        model = base.with_pieces(piece)
        theta = model.theta0 * (1 + 0.1 * rng.standard_normal((3, model.theta0.size)))
        ws, _ = model._workspace(theta, omega, False)
        eq = state_equations(ws)
        assert isinstance(eq, DenseEquations)
        assert isinstance(eq.lu, ReducedLU) is reduced, piece.name
        ss = model.matrices(theta, omega)
        X = np.linalg.solve(ss.A, (ss.B @ U[None, :, :, None] - model.M @ Dx[..., None]))
        s = 1j * omega[None, :, None, None]
        expected = ((ss.C + s * ss.Cd) @ X + ss.Cd @ Dx[..., None] + ss.D @ U[None, ..., None])
        np.testing.assert_allclose(model.response(theta, omega, U, Dx), expected[..., 0],
                                   rtol=1e-11, atol=1e-13 * np.abs(expected).max())


def test_the_loglike_benchmark_runs_the_reduced_coefficient_form():
    model = LateralModel(CASE_I["aircraft"], "I")
    omega = 2 * math.pi * np.arange(1, 101) / CASE_I["duration"]
    ws, _ = model._workspace(np.tile(model.theta0, (4, 1)), omega, False)
    eq = state_equations(ws)
    assert isinstance(eq, CoefficientEquations) and isinstance(eq.lu, ReducedLU)


@pytest.mark.parametrize("kind", ["sidewash_lag", "aileron_vortex", "fin_buildup"])
def test_pieces_over_walkers_and_frequencies_solve_as_the_dense_system(kind):
    """A free scale times a kernel fills the coefficients' full part."""
    base = LateralModel("navion-sweep30", "III")
    model = base.with_pieces(make_effect(kind, base.aircraft, base_case="III"))
    rng = np.random.default_rng(5)
    theta = model.theta0 + 0.3 * rng.standard_normal((4, model.theta0.size)) * (
        np.array([n.endswith(("scale_sidewash", "scale_aileron", "scale_fin"))
                  for n in model.param_names]) + 0.01)
    omega = np.linspace(0.1, 10.0, 19)
    U = _complex(rng, (omega.size, 2))
    Dx = 0.01 * _complex(rng, (4, omega.size, 4))
    np.testing.assert_allclose(model.response(theta, omega, U, Dx)[..., :4],
                               _dense_states(model, theta, omega, U, Dx), rtol=1e-12)


@pytest.mark.parametrize("ay", ["side_force", "kinematic"])
def test_batched_disturbance_transfer_equals_single_walkers_and_the_dense_form(ay):
    """A gust's transfer comes from A^-1 A0 e_j - e_j; the dense form (a system piece with
    nothing to do) forms B's gust column instead."""
    model = LateralModel("navion-sweep30", "I", ay=ay)
    rng = np.random.default_rng(6)
    theta = model.theta0 * (1 + 0.2 * rng.standard_normal((3, model.theta0.size)))
    omega = np.linspace(0.2, 8.0, 11)
    U = _complex(rng, (omega.size, 2))
    _, _, _, G, _ = model.response_and_disturbances(theta, omega, U, None, DISTURBANCES)
    for w in range(3):
        G1 = model.response_and_disturbances(theta[w], omega, U, None, DISTURBANCES)[3]
        np.testing.assert_allclose(G[w], G1, rtol=1e-14, atol=1e-15 * np.abs(G1).max())
    dense = model.with_pieces(make_effect("sensor_delay:phi", model.aircraft))
    full = np.concatenate([theta, np.zeros((3, 1))], axis=1)
    Gd = dense.response_and_disturbances(full, omega, U, None, DISTURBANCES)[3]
    np.testing.assert_allclose(G, Gd, rtol=1e-12, atol=1e-14 * np.abs(Gd).max())


def test_a_piece_may_not_write_the_summed_coefficients():
    """Aerodynamic pieces add to the parts; the sum they would have written is read-only."""
    class _Old(Piece):
        name, stage = "old_style", "aero"

        def apply(self, ws, values, columns, model):
            ws.Cx[:, :, 0, 0] += 1.0

    model = LateralModel("navion", "III", pieces=[_Old()])
    with pytest.raises(ValueError, match="read-only"):
        model.response(model.theta0, np.array([1.0]), np.ones((1, 2)))
