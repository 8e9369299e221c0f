"""The python-control NonlinearIOSystem: names, params dict, agreement with
the CVODES simulator."""

import control as ct
import numpy as np
import pytest

from samara_ctrl.plant import SpecimenError, samara_system, simulate


def test_names_and_params(norberg):
    sys = samara_system("norberg")
    assert isinstance(sys, ct.NonlinearIOSystem)
    assert sys.state_labels == ["theta", "theta_dot", "phi_dot", "v0"]
    assert sys.input_labels == ["psi", "cd0", "w"]
    assert sys.output_labels == ["theta", "theta_dot", "phi_dot", "v0", "lambda"]
    assert sys.params["mass"] == norberg.mass and sys.name == "norberg"
    sys6 = samara_system("norberg", with_position=True)
    assert sys6.state_labels[-2:] == ["phi", "z"]


def test_input_output_response_matches_cvodes(norberg):
    sys = samara_system(norberg)
    t = np.linspace(0, 1.0, 201)
    u = np.array([0.0, norberg.cd0, 0.0])
    x0 = [0.5, 0.0, 60.0, -0.5]
    r_ct = ct.input_output_response(sys, t, np.tile(u[:, None], (1, t.size)), x0,
                                    solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-11})
    r_cv = simulate(norberg, x0=x0, t_eval=t)
    assert np.allclose(r_ct.states, r_cv.states, rtol=1e-5, atol=1e-6)
    assert np.allclose(r_ct.outputs, r_cv.outputs, rtol=1e-5, atol=1e-6)


def test_params_dict_overrides(norberg):
    sys = samara_system(norberg)
    x = np.array([0.3, 0.0, 80.0, -0.8])
    u = np.array([0.0, norberg.cd0, 0.0])
    a = sys._rhs(0, x, u)
    b = sys.updfcn(0, x, u, {**sys.params, "mass": 2 * norberg.mass})
    assert not np.allclose(a, b)
    with pytest.raises(SpecimenError, match="'mass' must be > 0"):
        sys.updfcn(0, x, u, {**sys.params, "mass": -1.0})
    with pytest.raises(SpecimenError, match=r"unknown parameter\(s\) \['bogus'\]"):
        sys.updfcn(0, x, u, {"bogus": 1.0})


def test_lambda_output_is_eq14_and_finite_at_rest(norberg, norberg_trim):
    sys = samara_system(norberg)
    y = sys.output(0, norberg_trim.x, norberg_trim.u)
    assert y[-1] == pytest.approx(-norberg_trim.v0 / (norberg_trim.phi_dot * norberg.radius), rel=1e-12)
    y0 = sys.output(0, np.zeros(4), norberg_trim.u)
    assert np.all(np.isfinite(y0))


def test_cd0_in_params_is_refused_loudly(norberg):
    """cd0 is an input of the system; a params['cd0'] changed nothing before (#11)."""
    import control as ct
    import numpy as np
    import pytest
    from samara_ctrl.errors import InputError
    from samara_ctrl.plant import samara_system
    sys = samara_system(norberg)
    U = np.tile([[0.0], [norberg.cd0], [0.0]], (1, 2))
    with pytest.raises(InputError, match=r"params\['cd0'\] = 0.5: C_D0 is the system's input"):
        ct.input_output_response(sys, [0, 0.01], U, [0.3, 0, 80, -0.8], params={"cd0": 0.5})
    # the specimen's own value (a full dict) is harmless
    ct.input_output_response(sys, [0, 0.01], U, [0.3, 0, 80, -0.8],
                             params={"cd0": norberg.cd0, "f": norberg.f})
