"""Bring your own planar biped: description file -> gait -> H-inf output feedback -> walk, with a certificate.

Run from the repository root::

    .venv/bin/python examples/own_robot.py            # about a minute on 2 cores
    .venv/bin/python examples/own_robot.py --no-certificate

It writes out/examples/my_biped_gait.json and my_biped_walk.png, and prints what each stage found.
"""

import argparse
from pathlib import Path

from hinfwalk.control import Syntheses, controller
from hinfwalk.experiments.runner import run_scenario
from hinfwalk.experiments.schema import scenario_from_dict
from hinfwalk.gait import GaitSettings, optimize_gait
from hinfwalk.model import load
from hinfwalk.sim import SimOptions, Simulator
from hinfwalk.sim.poincare import poincare_jacobian

HERE = Path(__file__).parent
ROBOT = HERE / "my_biped.toml"


def main(certificate: bool = True, out: Path = Path("out/examples")) -> dict:
    model = load(ROBOT)  # validated; sizes, relabeling, phase row and fall points come from the file
    print(f"{model}: n = {model.n}, n_u = {model.n_u}, points {model.point_names}")

    # 1. a gait for the targets of the file's [gait] section (IPOPT)
    gait = optimize_gait(model, settings=GaitSettings.for_model(model))
    out.mkdir(parents=True, exist_ok=True)
    gait_file = gait.save(out / "my_biped_gait.json")
    m = gait.meta["margins"]
    print(
        f"gait: {gait.step_length:.3f} m at {gait.speed:.3f} m/s, period {gait.period:.3f} s, "
        f"delta^2 Psi = {m['delta2_psi']:.3f}, peak torque {m['peak_torque']:.1f} N m -> {gait_file}"
    )

    # 2. a scenario on this robot: the robust H-inf output feedback from joint positions, 5 % off the orbit
    scenario = scenario_from_dict(
        {
            "name": "my_biped_undisturbed",
            "robot": str(ROBOT),
            "gait": str(gait_file),
            "steps": 15,
            "controller": {"type": "hinf_output_feedback"},
            "initial": {"deviation": 0.05},
        }
    )
    designs = Syntheses(gait)
    run = run_scenario(scenario, designs)
    r = run.metrics
    print(
        f"walk: {r['status']}, {r['steps']} steps, Poincare deviation {r['max_poincare_deviation']:.4f} -> "
        f"{r['final_poincare_deviation']:.2e} rad/s"
    )
    run.result.plot(out / "my_biped_walk.png")  # the limit cycle, joints, torques, normal force
    print(f"figure: {out / 'my_biped_walk.png'}")

    # 3. the closed loop's Poincare-map certificate (the contact QP and torque limit are inactive near the orbit)
    rho = None
    if certificate:
        ctrl = controller(gait, "hinf_output_feedback", designs=designs, contact_aware=False, torque_limit=False)
        section = 0.5 * (gait.theta_plus + gait.theta_minus)
        cert = poincare_jacobian(
            Simulator(model, ctrl, mode="continuous", options=SimOptions(max_substep=2.5e-4)),
            gait,
            z_star=ctrl.nominal_state(section),
            section=section,
        )
        rho = cert.spectral_radius
        print(
            f"certificate: spectral radius of the Poincare map's Jacobian {rho:.4f} "
            f"({'stable' if rho < 1 else 'NOT stable'})"
        )
    return {
        "status": r["status"],
        "steps": r["steps"],
        "final_deviation": r["final_poincare_deviation"],
        "spectral_radius": rho,
    }


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--no-certificate", action="store_true", help="skip the Poincare certificate (about 50 s)")
    p.add_argument("--out", type=Path, default=Path("out/examples"))
    a = p.parse_args()
    main(certificate=not a.no_certificate, out=a.out)
