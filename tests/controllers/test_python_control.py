"""The controllers in python-control block diagrams (issue #11): the ZOH-discretised
plant, the LQR as a discrete system, ``ct.interconnect`` against the project's own
sampled-data loop, ``params=`` and ``create_statefbk_iosystem``."""

import warnings

import control as ct
import numpy as np
import pytest

from samara_ctrl.closed_loop import run_scenario, scenario_reference, simulate_closed_loop
from samara_ctrl.controllers import (CL_INPUTS, CL_STATES, REF_NAMES, controlled_plant,
                                     design_lqr, discrete_plant, lqr_iosystem, sampled_iosystem)
from samara_ctrl.errors import InputError, SamaraError
from samara_ctrl.plant import trim

DT = 0.02


@pytest.fixture(scope="module")
def cp():
    return controlled_plant("norberg")


@pytest.fixture(scope="module")
def tr(cp):
    return trim(cp.params)


@pytest.fixture(scope="module")
def heave(cp, tr):
    return design_lqr(cp, "heave", dt=DT, trim=tr)


def _block_loop(cp, ctrl, **kw):
    return ct.interconnect([discrete_plant(cp, ctrl.dt), ctrl.iosystem(**kw)],
                           inputs=list(REF_NAMES) + ["w"],
                           outputs=list(CL_STATES) + ["psi_cmd", "cd0_cmd"], name="block_loop")


# ------------------------------------------------------------ the discrete plant
def test_discrete_plant_signals_dt_and_one_step(cp, tr):
    sysd = discrete_plant(cp, DT)
    assert sysd.dt == DT and sysd.isdtime(strict=True)
    assert sysd.state_labels == list(CL_STATES) == sysd.output_labels
    assert sysd.input_labels == list(CL_INPUTS)
    xe, ue = cp.equilibrium(tr)
    # the trim is a fixed point of the sampled plant
    np.testing.assert_allclose(sysd.updfcn(0.0, xe, ue, {}), xe, rtol=0, atol=1e-9)
    # one step from a perturbed state = the continuous plant integrated over dt (ZOH)
    x0, u = xe + [0.01, 0, 0, 0.002, 0, 0], ue + [0.01, 0.05, 0.1]
    ref = ct.input_output_response(cp.nlsys(), [0.0, DT], np.tile(u[:, None], 2), x0,
                                   solve_ivp_method="LSODA",
                                   solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-13})
    tight = discrete_plant(cp, DT, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tight.updfcn(0.0, x0, u, {}), ref.states[:, -1], rtol=0, atol=1e-9)
    # at the closed loop's CVODES tolerances (rtol 1e-8) one step is off by 2.6e-7 (theta_dot)
    np.testing.assert_allclose(sysd.updfcn(0.0, x0, u, {}), ref.states[:, -1], rtol=1e-6,
                               atol=1e-8)


def test_discrete_plant_lambda_output_and_bad_dt(cp, tr):
    sysd = discrete_plant(cp, DT, lambda_output=True)
    assert sysd.output_labels == list(CL_STATES) + ["lambda"]
    xe, ue = cp.equilibrium(tr)
    y = sysd.outfcn(0.0, xe, ue, {})
    lam = -tr.v0 / (tr.x[2] * cp.params.radius)               # lambda = -v0 / (phi_dot R)
    assert y[-1] == pytest.approx(lam, rel=1e-9)
    with pytest.raises(InputError, match="dt must be a positive number"):
        discrete_plant(cp, 0.0)


def test_continuous_plant_with_discrete_lqr_is_refused_by_python_control(cp, heave):
    """Why the ZOH plant exists: python-control does not mix time bases."""
    with pytest.raises(ValueError, match="incompatible timebases"):
        ct.interconnect([cp.nlsys(), heave.iosystem()], inputs=list(REF_NAMES) + ["w"],
                        outputs=list(CL_STATES))


# ------------------------------------------------------------ the LQR as a system
def test_lqr_iosystem_signals(heave):
    sys = heave.iosystem()
    assert sys.dt == heave.dt
    assert sys.input_labels == list(CL_STATES) + ["theta_ref", "v0_ref"]
    assert sys.output_labels == ["psi_cmd", "cd0_cmd"]
    assert sys.state_labels == ["int_v0_err"]
    assert sys.name == "lqr-heave"
    with pytest.raises(InputError, match="needs an LQRController"):
        lqr_iosystem(object())


@pytest.mark.parametrize("loop", ["pitch", "heave", "mimo"])
def test_lqr_iosystem_is_the_call_law(cp, tr, loop):
    """Output and update equal LQRController.__call__ (commands and integrators), also
    where the command box clips and the anti-windup holds the integrator."""
    ctrl = design_lqr(cp, loop, dt=DT, trim=tr)
    sys = ctrl.iosystem()
    xe, _ = cp.equilibrium(tr)
    rng = np.random.default_rng(3)
    ref = (tr.theta, tr.v0)
    clipped = 0
    for _ in range(20):
        x = xe + rng.normal(0, [0.02, 0.2, 2.0, 0.01, 0.02, 0.05])
        z = rng.normal(0, 0.02, len(ctrl.outputs))
        ctrl.z = z.copy()
        u = ctrl(0.0, x, ref)
        inp = np.concatenate([x, ref])
        np.testing.assert_array_equal(sys.outfcn(0.0, z, inp, {}), u)
        np.testing.assert_array_equal(sys.updfcn(0.0, z, inp, {}), ctrl.z)
        clipped += bool(np.all(ctrl.z == z))
    assert clipped > 0, "no sample exercised the anti-windup"


def test_lqr_iosystem_unclipped_is_the_linear_law(cp, tr, heave):
    sys = heave.iosystem(clip=False)
    xe, ue = cp.equilibrium(tr)
    x = xe + [0, 0, 0, 0.05, 0, 0]                        # far off: the box would clip
    z = np.zeros(1)
    u = sys.outfcn(0.0, z, np.concatenate([x, [tr.theta, tr.v0]]), {})
    expect = ue[:2].copy()
    expect[1] -= heave.K[0, 3] * 0.05
    np.testing.assert_allclose(u, expect, rtol=1e-12)
    assert not (heave.cplant.drag.lower <= u[1] <= heave.cplant.drag.upper)


# ------------------------------------------------------------ acceptance: the heave step
def test_interconnect_reproduces_closed_loop_heave_step(cp, tr, heave):
    """``ct.interconnect`` + ``ct.input_output_response`` against
    ``run_scenario("norberg", "heave-step", "lqr")`` (what ``samara-ctrl closed-loop
    norberg --scenario heave-step --controller lqr`` runs): the states at every sample
    time agree to 1e-6 (measured: bit-identical, both run the same CVODES function
    from the same states with the same commands), the held commands too.  The drag
    command reaches its lower limit 0.02 here, so the box and the anti-windup are
    exercised."""
    out = run_scenario("norberg", "heave-step", "lqr", dt=DT)
    res = out["result"]
    assert res.controller == heave.name
    ref, _ = scenario_reference("heave-step", cp, tr, "heave")
    n = res.t_samples.size
    T = np.arange(n + 1) * DT
    U = np.vstack([np.array([ref(t) for t in T]).T, np.zeros(T.size)])
    xe, _ = cp.equilibrium(tr)
    resp = ct.input_output_response(_block_loop(cp, heave), T, U, np.concatenate([xe, [0.0]]))
    x_samples = res.response.states[:, ::4]                 # 4 substeps per sample
    np.testing.assert_allclose(res.response.time[::4], T, rtol=0, atol=1e-12)
    gap = np.max(np.abs(resp.states[:6] - x_samples))
    assert gap <= 1e-6, gap
    np.testing.assert_allclose(resp.outputs[6:, :-1], res.u_samples, rtol=0, atol=1e-9)
    assert np.min(res.u_samples[1]) == pytest.approx(cp.drag.lower)   # the box is active
    # without the box the same diagram runs a different (unlimited) loop
    free = ct.input_output_response(_block_loop(cp, heave, clip=False), T, U,
                                    np.concatenate([xe, [0.0]]))
    assert np.min(free.outputs[7]) < cp.drag.lower


# ------------------------------------------------------------ params=
def test_nlsys_honours_params(cp, tr):
    sys = cp.nlsys()
    assert sys.params["mass"] == cp.params.mass
    xe, ue = cp.equilibrium(tr)
    heavy = {"mass": 1.2 * cp.params.mass}
    d_nominal = sys._rhs(0.0, xe, ue)
    np.testing.assert_allclose(d_nominal, 0.0, atol=1e-8)
    d_heavy = sys.updfcn(0.0, xe, ue, heavy)
    other = controlled_plant(cp.params.replace(**heavy))
    np.testing.assert_allclose(d_heavy, np.asarray(other.f(xe, ue, other.p)).ravel(), rtol=1e-12)
    assert abs(d_heavy[3]) > 1e-3                         # heavier: it accelerates downwards
    t = np.linspace(0, 0.2, 11)
    U = np.tile(ue[:, None], t.size)
    r0 = ct.input_output_response(sys, t, U, xe)
    r1 = ct.input_output_response(sys, t, U, xe, params=heavy)
    assert np.max(np.abs(r1.states[3] - r0.states[3])) > 1e-3
    with pytest.raises(SamaraError, match="unknown parameter.*'maas'"):
        ct.input_output_response(sys, t, U, xe, params={"maas": 1.0})
    for system in (sys, discrete_plant(cp, DT)):           # cd0 is a state here, not a param
        with pytest.raises(InputError, match="'cd0' is not a parameter of the controlled plant"):
            system.updfcn(0.0, xe, ue, {"cd0": 0.5})


def test_discrete_plant_honours_params(cp, tr):
    sysd = discrete_plant(cp, DT)
    xe, ue = cp.equilibrium(tr)
    heavy = {"mass": 1.2 * cp.params.mass}
    other = discrete_plant(controlled_plant(cp.params.replace(**heavy)), DT)
    np.testing.assert_allclose(sysd.updfcn(0.0, xe, ue, heavy), other.updfcn(0.0, xe, ue, {}),
                               rtol=1e-12)
    r = ct.input_output_response(sysd, np.arange(3) * DT, np.tile(ue[:, None], 3), xe,
                                 params=heavy)
    assert abs(r.states[3, -1] - xe[3]) > 1e-4


def test_nlsys_lambda_output(cp, tr):
    sys = cp.nlsys(lambda_output=True)
    assert sys.output_labels == list(CL_STATES) + ["lambda"]
    xe, ue = cp.equilibrium(tr)
    assert sys.outfcn(0.0, xe, ue, {})[-1] == pytest.approx(-tr.v0 / (tr.x[2] * cp.params.radius))


# ------------------------------------------------------------ create_statefbk_iosystem
def test_create_statefbk_iosystem_continuous_plant(cp, tr, heave):
    """The outputs are the states, so python-control's factory accepts the plant;
    with ``lambda`` among the outputs it refuses the 6-column gain."""
    Kx = heave.K[:, :6]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "cannot verify system output is system state")
        ctrl, clsys = ct.create_statefbk_iosystem(cp.nlsys(), Kx, control_indices=["cd0_cmd"])
        with pytest.raises(ct.ControlArgument, match="control gain must be an array"):
            ct.create_statefbk_iosystem(cp.nlsys(lambda_output=True), Kx,
                                        control_indices=["cd0_cmd"])
    assert ctrl.output_labels == ["cd0_cmd"] and ctrl.ninputs == 6 + 1 + 6
    # the block version (samara + servo + drag) the same way, with lambda left out
    blocks = cp.interconnected(lambda_output=False)
    assert blocks.output_labels == list(CL_STATES)
    assert cp.interconnected().output_labels[-1] == "lambda"          # default unchanged
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "cannot verify system output is system state")
        ct.create_statefbk_iosystem(blocks, Kx, control_indices=["cd0_cmd"])
    # at the trim (xd = x_e, ud = cd0_e, psi_cmd = psi_e, still air) the loop rests
    xe, ue = cp.equilibrium(tr)
    value = dict(zip([f"xd[{i}]" for i in range(6)], xe), **{"ud[0]": ue[1], "psi_cmd": ue[0],
                                                              "w": 0.0})
    assert sorted(clsys.input_labels) == sorted(value)
    u_cl = np.array([value[k] for k in clsys.input_labels])
    np.testing.assert_allclose(clsys._rhs(0.0, xe, u_cl), 0.0, atol=1e-8)


def test_create_statefbk_iosystem_discrete_matches_project_loop(cp, tr, heave):
    """python-control's own discrete state feedback with integral action, on the ZOH
    plant, is the project's LQR where no command is clipped: its 'summer'
    z[k+1] = z[k] + C (x - xd) is dt times ours, so K_i = K_z dt.  The states agree to
    3.8e-9 (measured; the commands differ in round-off, which CVODES's adaptive steps
    amplify to its tolerance), asserted to 1e-7."""
    K = np.hstack([heave.K[:, :6], heave.K[:, 6:] * DT])
    C = np.zeros((1, 6))
    C[0, 3] = 1.0
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "cannot verify system output is system state")
        _, clsys = ct.create_statefbk_iosystem(discrete_plant(cp, DT), K, integral_action=C,
                                               control_indices=["cd0_cmd"])
    assert clsys.dt == DT
    xe, ue = cp.equilibrium(tr)
    x0 = xe + [0.0, 0.0, 0.0, 0.004, 0.0, 0.0]            # a small heave disturbance
    n = 50
    res = simulate_closed_loop(cp, heave, n * DT, dt=DT, x0=x0, trim=tr)
    lo, hi = cp.drag.lower, cp.drag.upper
    assert lo < res.u_samples[1].min() and res.u_samples[1].max() < hi   # unclipped case
    T = np.arange(n + 1) * DT
    value = dict(zip([f"xd[{i}]" for i in range(6)], xe), **{"ud[0]": ue[1], "psi_cmd": ue[0],
                                                              "w": 0.0})
    assert sorted(clsys.input_labels) == sorted(value)
    U = np.array([np.full(T.size, value[k]) for k in clsys.input_labels])
    resp = ct.input_output_response(clsys, T, U, np.concatenate([x0, [0.0]]))
    gap = np.max(np.abs(resp.states[:6] - res.response.states[:, ::4]))
    assert gap <= 1e-7, gap          # measured 3.8e-9: round-off of K_z dt, CVODES's steps


# ------------------------------------------------------------ any sampled controller, the MPC
def _scenario_inputs(cp, tr, res, loop="heave"):
    ref, target = scenario_reference("heave-step", cp, tr, loop)
    T = np.arange(res.t_samples.size + 1) * DT
    return T, np.vstack([np.array([ref(t) for t in T]).T, np.zeros(T.size)]), target


def test_sampled_iosystem_calls_the_controller_once_per_sample(cp, tr, heave):
    calls = []

    def ctrl(t, x, ref):
        calls.append((t, x.copy()))
        return heave(t, x, ref)

    ctrl.dt, ctrl.reset, ctrl.name = DT, heave.reset, "counted"
    loop = ct.interconnect([discrete_plant(cp, DT), sampled_iosystem(ctrl)],
                           inputs=list(REF_NAMES) + ["w"], outputs=list(CL_STATES))
    xe, _ = cp.equilibrium(tr)
    T = np.arange(11) * DT
    U = np.vstack([np.full(T.size, tr.theta), np.full(T.size, 0.95 * tr.v0), np.zeros(T.size)])
    heave.target((tr.theta, 0.95 * tr.v0))
    resp = ct.input_output_response(loop, T, U, np.concatenate([xe, [0.0]]))
    # once per sample (python-control also updates once after the last time)
    assert [c[0] for c in calls] == pytest.approx(list(T))
    np.testing.assert_array_equal(calls[0][1], xe)
    assert resp.states[-1, -1] == T.size - 1
    # the same diagram again: the controller is reset (integrator from zero), same answer
    again = ct.input_output_response(loop, T, U, np.concatenate([xe, [0.0]]))
    np.testing.assert_array_equal(again.states, resp.states)
    with pytest.raises(InputError, match="give the sample time dt"):
        sampled_iosystem(lambda t, x, ref: (0.0, 0.1))


def test_mpc_interconnect_reproduces_closed_loop_heave_step(cp, tr):
    """The MPC (RTI with HPIPM, its warm start, wind estimate and integrator held in
    Python) wrapped by ``MPCController.iosystem()`` in ``ct.interconnect``, against
    ``run_scenario("norberg", "heave-step", "mpc")``: the states at the sample times
    agree to 1e-6 (measured: bit-identical, the same solver calls in the same order)."""
    from samara_ctrl.controllers import MPCController

    res = run_scenario("norberg", "heave-step", "mpc", dt=DT)["result"]
    mpc = MPCController(cp, "heave", dt=DT, trim=tr)
    assert mpc.name == res.controller
    T, U, target = _scenario_inputs(cp, tr, res)
    mpc.target(target)                       # as run_scenario: the step's target solved first
    loop = ct.interconnect([discrete_plant(cp, DT), mpc.iosystem()],
                           inputs=list(REF_NAMES) + ["w"],
                           outputs=list(CL_STATES) + ["psi_cmd", "cd0_cmd"])
    xe, _ = cp.equilibrium(tr)
    resp = ct.input_output_response(loop, T, U, np.concatenate([xe, [0.0]]))
    gap = np.max(np.abs(resp.states[:6] - res.response.states[:, ::4]))
    assert gap <= 1e-6, gap
    np.testing.assert_allclose(resp.outputs[6:, :-1], res.u_samples, rtol=0, atol=1e-9)
    assert mpc.fallbacks == 0 and mpc.k == T.size          # one extra call after the end


@pytest.mark.parametrize("kind", ["lqr", "mpc"])
def test_interconnect_reproduces_closed_loop_gust_with_wind_ramp(cp, tr, kind):
    """The gust scenario (MIMO loop, 1-cos gust): with ``wind="ramp"`` and ``w_next =
    gust(t + dt)`` the diagram is the project's loop (states within 1e-6; measured
    bit-identical for the LQR and the MPC); with the wind held over each interval it is
    not (measured: v0 off by 0.030 m/s with the LQR, 0.032 m/s with the MPC)."""
    from samara_ctrl.closed_loop import gust_one_minus_cos
    from samara_ctrl.controllers import MPCController

    out = run_scenario("norberg", "gust", kind, dt=DT)
    res = out["result"]
    mimo = (design_lqr(cp, "mimo", dt=DT, trim=tr) if kind == "lqr"
            else MPCController(cp, "mimo", dt=DT, trim=tr))
    assert mimo.name == res.controller
    gust = gust_one_minus_cos(0.5, 0.4, 0.5)
    T = np.arange(res.t_samples.size + 1) * DT
    refs = np.vstack([np.full(T.size, tr.theta), np.full(T.size, tr.v0)])
    xe, _ = cp.equilibrium(tr)
    X0 = np.concatenate([xe, np.zeros(len(mimo.iosystem().state_labels))])
    ramp = ct.interconnect([discrete_plant(cp, DT, wind="ramp"), mimo.iosystem()],
                           inputs=list(REF_NAMES) + ["w", "w_next"], outputs=list(CL_STATES))
    r = ct.input_output_response(ramp, T, np.vstack([refs, gust(T), gust(T + DT)]), X0)
    gap = np.max(np.abs(r.states[:6] - res.response.states[:, ::4]))
    assert gap <= 1e-6, gap
    held = ct.interconnect([discrete_plant(cp, DT), mimo.iosystem()],
                           inputs=list(REF_NAMES) + ["w"], outputs=list(CL_STATES))
    h = ct.input_output_response(held, T, np.vstack([refs, gust(T)]), X0)
    assert np.max(np.abs(h.states[3] - res.response.states[3, ::4])) > 1e-4
    with pytest.raises(InputError, match="wind must be 'hold' or 'ramp'"):
        discrete_plant(cp, DT, wind="linear")


def test_reference_from_a_block(cp, tr, heave):
    """References produced by another discrete block (zero in python-control's first
    pass over the diagram) are not solved as targets; the loop is the scenario's."""
    ref, target = scenario_reference("heave-step", cp, tr, "heave")
    gen = ct.nlsys(None, lambda t, x, u, params: np.asarray(ref(t), dtype=float), inputs=0,
                   outputs=list(REF_NAMES), dt=DT, name="reference")
    loop = ct.interconnect([gen, discrete_plant(cp, DT), heave.iosystem()], inputs=["w"],
                           outputs=list(CL_STATES))
    T = np.arange(101) * DT
    xe, _ = cp.equilibrium(tr)
    r = ct.input_output_response(loop, T, np.zeros((1, T.size)), np.concatenate([xe, [0.0]]))
    direct = ct.input_output_response(_block_loop(cp, heave), T,
                                      np.vstack([np.array([ref(t) for t in T]).T,
                                                 np.zeros(T.size)]),
                                      np.concatenate([xe, [0.0]]))
    np.testing.assert_array_equal(r.states, direct.states)


def test_block_diagram_matches_the_cli_csv(cp, tr, heave, tmp_path):
    """Against ``samara-ctrl closed-loop norberg --scenario heave-step --controller lqr
    --csv``, run as a user would (a subprocess, outside the checkout): the states at the
    sample times agree to the CSV's 10 significant digits."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "samara_ctrl", "closed-loop", "norberg",
                           "--scenario", "heave-step", "--controller", "lqr", "--csv", "hs.csv"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = np.genfromtxt(tmp_path / "hs.csv", delimiter=",", names=True)
    x_cli = np.vstack([data[s] for s in CL_STATES])[:, ::4]
    ref, _ = scenario_reference("heave-step", cp, tr, "heave")
    T = np.arange(x_cli.shape[1]) * DT
    np.testing.assert_allclose(data["t"][::4], T, rtol=0, atol=1e-9)
    U = np.vstack([np.array([ref(t) for t in T]).T, np.zeros(T.size)])
    xe, _ = cp.equilibrium(tr)
    resp = ct.input_output_response(_block_loop(cp, heave), T, U, np.concatenate([xe, [0.0]]))
    np.testing.assert_allclose(resp.states[:6], x_cli, rtol=1e-9, atol=1e-12)
