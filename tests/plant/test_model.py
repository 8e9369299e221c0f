"""Physics of the one model definition: Eq. 11 form, AD vs finite differences,
rest start, invariances, and the optional effects' neutral defaults."""

import math

import numpy as np
import pytest

from samara_ctrl.plant import PARAM_NAMES, get_model, simulate, specimen
from samara_ctrl.plant.model import INPUTS, STATES

STATES_SAMPLE = [
    np.array([0.3, 0.0, 80.0, -0.8]),
    np.array([1.0, 15.0, 20.0, -1.5]),
    np.array([-0.2, -3.0, 40.0, -0.4]),
    np.array([0.6, 2.0, 120.0, 0.3]),
]
INPUT_SAMPLE = [np.array([0.0, 0.124, 0.0]), np.array([0.1, 0.3, 0.2]), np.array([-0.2, 0.05, -0.5])]


def _f(model, x, u, p):
    return np.asarray(model.f(x, u, p)).ravel()


def test_signal_names():
    m = get_model()
    assert m.states == STATES == ("theta", "theta_dot", "phi_dot", "v0")
    assert m.inputs == INPUTS == ("psi", "cd0", "w")
    assert m.outputs == STATES + ("lambda",)
    m6 = get_model(with_position=True)
    assert m6.states == STATES + ("phi", "z")


@pytest.mark.parametrize("x", STATES_SAMPLE)
@pytest.mark.parametrize("u", INPUT_SAMPLE)
def test_rhs_satisfies_eq11(norberg, x, u):
    """theta_ddot and phi_ddot solve the paper's Eq. 11 (with phi_ddot) exactly."""
    m = get_model()
    p = norberg.vector()
    xd = _f(m, x, u, p)
    fy, fz, my, mz = np.asarray(m.loads(x, u, p)).ravel()
    th, thd, phd, _ = x
    psi = u[0]
    tdd, pdd = xd[1], xd[2]
    inertia = norberg.inertia
    s, c = math.sin(th), math.cos(th)
    lhs1 = (tdd * math.cos(psi) + phd**2 * s * c * math.cos(psi) + 2 * phd * thd * s * math.sin(psi)
            - pdd * c * math.sin(psi))
    lhs2 = (tdd * math.sin(psi) + phd**2 * s * c * math.sin(psi) - 2 * phd * thd * s * math.cos(psi)
            + pdd * c * math.cos(psi))
    scale = abs(my / inertia) + abs(mz / inertia) + phd**2 + 1.0
    assert lhs1 == pytest.approx(-my / inertia, abs=1e-12 * scale)
    assert lhs2 == pytest.approx(mz / inertia, abs=1e-12 * scale)
    vdot = -norberg.g + (fy * c * math.sin(psi) + fz * c * math.cos(psi)) / norberg.mass
    assert xd[3] == pytest.approx(vdot, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("x", STATES_SAMPLE)
@pytest.mark.parametrize("u", INPUT_SAMPLE)
def test_ad_jacobian_matches_finite_differences(norberg, x, u):
    m = get_model()
    p = norberg.vector()
    A, B, C, D = (np.asarray(M) for M in m.jac(x, u, p))
    for J, z, arg in ((A, x, 0), (B, u, 1)):
        fd = np.zeros_like(J)
        for j in range(z.size):
            h = 1e-6 * max(1.0, abs(z[j]))
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            args_p = [x, u, p]
            args_m = [x, u, p]
            args_p[arg], args_m[arg] = zp, zm
            fd[:, j] = (_f(m, *args_p) - _f(m, *args_m)) / (2 * h)
        scale = np.maximum(np.abs(J), 1.0)
        assert np.max(np.abs(J - fd) / scale) < 1e-5


def test_rest_start_is_finite_with_finite_jacobian(norberg):
    m = get_model()
    u = np.array([0.0, norberg.cd0, 0.0])
    xd = _f(m, np.zeros(4), u, norberg.vector())
    assert np.all(np.isfinite(xd))
    assert xd[3] == pytest.approx(-norberg.g)          # free fall: no air load at rest
    assert np.allclose(xd[:3], 0.0)
    for M in m.jac(np.zeros(4), u, norberg.vector()):
        assert np.all(np.isfinite(np.asarray(M)))


def test_rest_start_simulation_is_finite_and_lands_on_trim(norberg, norberg_trim):
    resp = simulate(norberg, t_end=3.0)
    assert np.all(np.isfinite(resp.states)) and np.all(np.isfinite(resp.outputs))
    assert np.allclose(resp.states[:, -1], norberg_trim.x, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("x", STATES_SAMPLE)
def test_vertical_wind_is_galilean(norberg, x):
    """Aerodynamics see only v0 - w: pitch and yaw accelerations are invariant."""
    m = get_model()
    p = norberg.vector()
    w = 0.37
    a = _f(m, x, [0.05, 0.2, w], p)
    b = _f(m, x - np.array([0, 0, 0, w]), [0.05, 0.2, 0.0], p)
    assert np.allclose(a, b, rtol=1e-12, atol=1e-9)


def test_falling_blade_spins_up(norberg):
    """At zero spin in descent every element sees alpha = 90 deg; the thin-airfoil
    force then points along +y_3, so the yaw moment spins the samara up."""
    m = get_model()
    xd = _f(m, np.array([0.4, 0.0, 0.0, -0.7]), [0.0, norberg.cd0, 0.0], norberg.vector())
    assert xd[2] > 0


def test_position_states_integrate_yaw_rate_and_velocity(norberg):
    m6 = get_model(with_position=True)
    x = np.array([0.3, 0.1, 80.0, -0.8, 1.0, 10.0])
    xd = np.asarray(m6.f(x, [0, norberg.cd0, 0], norberg.vector())).ravel()
    xd4 = _f(get_model(), x[:4], [0, norberg.cd0, 0], norberg.vector())
    assert np.allclose(xd[:4], xd4, rtol=1e-14)
    assert xd[4] == 80.0 and xd[5] == -0.8


def test_inertia_is_eq10(norberg):
    assert norberg.inertia == pytest.approx(norberg.f * norberg.mass * norberg.radius**2 / 3)


class TestEffects:
    """Optional effects are parameters of the one model and neutral by default."""

    x = np.array([0.35, 0.5, 80.0, -0.9])
    u = np.array([0.02, 0.124, 0.0])

    def test_defaults_are_neutral(self, norberg):
        assert norberg.k_lev == 1.0 and norberg.psi0 == 0.0
        assert norberg.cds == 0.0 and norberg.m_a == 0.0

    def test_roll_offset_equals_shifted_psi(self, norberg):
        m = get_model()
        a = _f(m, self.x, self.u, norberg.replace(psi0=0.03).vector())
        b = _f(m, self.x, self.u + [0.03, 0, 0], norberg.vector())
        assert np.allclose(a, b, rtol=1e-14, atol=1e-12)

    def test_seed_drag_opposes_descent(self, norberg):
        m = get_model()
        a = _f(m, self.x, self.u, norberg.vector())
        b = _f(m, self.x, self.u, norberg.replace(cds=1e-5).vector())
        expected = 0.5 * norberg.rho * 1e-5 * 0.9**2 / norberg.mass
        assert b[3] - a[3] == pytest.approx(expected, rel=1e-10)
        assert np.allclose(a[:3], b[:3], rtol=1e-14)

    def test_added_mass_scales_heave(self, norberg):
        m = get_model()
        a = _f(m, self.x, self.u, norberg.vector())
        b = _f(m, self.x, self.u, norberg.replace(m_a=norberg.mass).vector())
        assert b[3] == pytest.approx(a[3] / 2, rel=1e-12)

    def test_lev_gain_scales_lift(self, norberg):
        m = get_model()
        la = np.asarray(m.loads(self.x, self.u, norberg.vector())).ravel()
        lb = np.asarray(m.loads(self.x, self.u, norberg.replace(k_lev=1.3).vector())).ravel()
        assert lb[1] > la[1]          # more normal force on the blade


def test_param_vector_order(norberg):
    v = norberg.vector()
    for i, name in enumerate(PARAM_NAMES):
        assert v[i] == getattr(norberg, name)


def test_other_specimen_builds(norberg):
    assert specimen("holden-2").mass > norberg.mass
