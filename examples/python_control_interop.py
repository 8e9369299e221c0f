"""Use the samara plant with python-control: a NonlinearIOSystem with named
signals and a params dict, find_operating_point, exact linearisation, and a
linear step response of the feathering-angle input.

Run:  python examples/python_control_interop.py [--out DIR]
Writes DIR/norberg_psi_step.png.
"""

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import control as ct  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from samara_ctrl.plant import linearize, samara_system, specimen, trim  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="output folder for the figure")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    p = specimen("norberg")
    sys = samara_system(p)
    print(sys)
    tr = trim(p)

    # python-control's own equilibrium finder, started 5 % off, lands on our trim
    op = ct.find_operating_point(sys, tr.x * [1.05, 0, 0.95, 1.05], tr.u, return_result=True)
    print("find_operating_point - trim:", np.max(np.abs(op.states - tr.x)))

    lin = linearize(tr)                       # exact AD Jacobians, names kept
    fd = sys.linearize(tr.x, tr.u)            # python-control finite differences
    print("max |A_AD - A_FD| / max|A|:", np.max(np.abs(lin.A - fd.A)) / np.max(np.abs(lin.A)))
    print("poles:", np.round(lin.poles(), 3))

    # 1 deg feathering step: linear model against the nonlinear plant
    t = np.linspace(0, 1.0, 501)
    dpsi = math.radians(1.0)
    lin_resp = ct.forced_response(lin, t, np.vstack([np.full_like(t, dpsi), 0 * t, 0 * t]))
    u = np.tile(tr.u[:, None], (1, t.size))
    u[0] += dpsi
    nl = ct.input_output_response(sys, t, u, tr.x, solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    axes[0].plot(t, np.degrees(lin_resp.outputs[0]), label="linearised")
    axes[0].plot(t, np.degrees(nl.outputs[0] - tr.theta), "--", label="nonlinear")
    axes[0].set_ylabel(r"$\Delta\theta$ (deg)")
    axes[1].plot(t, lin_resp.outputs[3], label="linearised")
    axes[1].plot(t, nl.outputs[3] - tr.v0, "--", label="nonlinear")
    axes[1].set_ylabel(r"$\Delta v_0$ (m/s)")
    for ax in axes:
        ax.set_xlabel("time t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle("Norberg: response to a 1 deg feathering-angle step")
    fig.tight_layout()
    path = out / "norberg_psi_step.png"
    fig.savefig(path, dpi=110)
    gap = np.max(np.abs(np.degrees(lin_resp.outputs[0] - (nl.outputs[0] - tr.theta))))
    print(f"linear vs nonlinear pitch, 1 deg step: max gap {gap:.3f} deg; "
          f"steady d(theta) = {np.degrees(nl.outputs[0, -1] - tr.theta):.2f} deg")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
