"""The sampled-data closed loop as a python-control block diagram: the controlled
plant with a zero-order hold, the project's LQR and MPC as discrete systems, wired by
signal name with ct.interconnect and run with ct.input_output_response; the result
is checked against the project's own loop (samara-ctrl closed-loop norberg
--scenario heave-step --controller lqr / mpc).

Run:  python examples/closed_loop_python_control.py [--out DIR]
Writes DIR/norberg_heave_step_block_diagram.png.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import control as ct  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from samara_ctrl.closed_loop import run_scenario, scenario_reference  # noqa: E402
from samara_ctrl.controllers import (CL_STATES, MPCController, controlled_plant,  # noqa: E402
                                     design_lqr, discrete_plant)
from samara_ctrl.plant import trim  # noqa: E402

DT = 0.02


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder for the figure")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    cp = controlled_plant("norberg")
    tr = trim(cp.params)
    ref, target = scenario_reference("heave-step", cp, tr, "heave")

    # python-control cannot mix a continuous plant with a discrete controller: sample
    # the plant exactly (ZOH over dt, the one model integrated by CVODES)
    plant = discrete_plant(cp, DT)
    lqr = design_lqr(cp, "heave", dt=DT, trim=tr)
    mpc = MPCController(cp, "heave", dt=DT, trim=tr)
    for c in (lqr, mpc):
        c.target(target)                      # solve the step's steady target up front

    T = np.arange(201) * DT                   # 4 s at 50 Hz
    U = np.vstack([np.array([ref(t) for t in T]).T, np.zeros(T.size)])   # theta_ref, v0_ref, w
    xe, _ = cp.equilibrium(tr)

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ctrl, style in ((lqr, "-"), (mpc, "--")):
        loop = ct.interconnect([plant, ctrl.iosystem()], inputs=["theta_ref", "v0_ref", "w"],
                               outputs=list(CL_STATES) + ["psi_cmd", "cd0_cmd"],
                               name=f"norberg + {ctrl.name}")
        print(loop)
        X0 = np.concatenate([xe, np.zeros(loop.nstates - 6)])
        resp = ct.input_output_response(loop, T, U, X0)

        kind = "lqr" if ctrl is lqr else "mpc"
        own = run_scenario("norberg", "heave-step", kind, dt=DT)["result"]
        gap = np.max(np.abs(resp.states[:6] - own.response.states[:, ::4]))
        print(f"{ctrl.name}: ct.interconnect vs samara-ctrl closed-loop, max |state gap| at "
              f"the samples = {gap:.3g}")
        assert gap <= 1e-6, gap

        axes[0].plot(T, resp.outputs[3], style, label=ctrl.name)
        axes[1].plot(T, resp.outputs[7], style, drawstyle="steps-post", label=ctrl.name)
    axes[0].plot(T, U[1], "k:", label="v0 reference")
    axes[0].set_ylabel("descent speed v0 (m/s)")
    axes[1].set_ylabel("drag command cd0_cmd (-)")
    for ax in axes:
        ax.set_xlabel("time t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle("Norberg heave step: python-control block diagram (ZOH plant + controller)")
    fig.tight_layout()
    path = out / "norberg_heave_step_block_diagram.png"
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
