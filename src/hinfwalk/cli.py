"""The ``hinfwalk`` command line (Typer + Rich)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(
    help="hinfwalk: robust orbital stabilization of underactuated walking robots (Montano et al. 2016, RABBIT).",
    no_args_is_help=True,
    add_completion=False,
)
model_app = typer.Typer(help="The biped model.", no_args_is_help=True)
app.add_typer(model_app, name="model")

console = Console()


@model_app.command("info")
def model_info(
    rotor_inertia: bool = typer.Option(True, help="Add the reflected rotor inertia to the actuated joints."),
):
    """Parameter table of RABBIT (SPEC section 2), total mass and leg length."""
    from .model import rabbit

    m = rabbit(rotor_inertia=rotor_inertia)
    p = m.params
    table = Table(title="RABBIT (Chevallereau et al. 2003)")
    for col in ("link", "mass [kg]", "length [m]", "inertia about CoM [kg m^2]", "CoM position [m]"):
        table.add_column(col)
    table.add_row("torso", f"{p.torso_mass:g}", f"{p.torso_length:g}", f"{p.torso_inertia:g}", f"{p.torso_com:g} above the hip")
    table.add_row("femur (x2)", f"{p.femur_mass:g}", f"{p.femur_length:g}", f"{p.femur_inertia:g}", f"{p.femur_com:g} from the hip")
    table.add_row("tibia (x2)", f"{p.tibia_mass:g}", f"{p.tibia_length:g}", f"{p.tibia_inertia:g}", f"{p.tibia_com:g} from the knee")
    console.print(table)
    console.print(f"total mass      {p.total_mass:g} kg")
    console.print(f"leg length      {p.leg_length:g} m")
    console.print(
        f"rotor inertia   {p.rotor_inertia:g} kg m^2 x gear {p.gear_ratio:g}^2 = {p.rotor_inertia * p.gear_ratio**2:.3f} kg m^2 "
        f"({'added' if p.use_rotor_inertia else 'not added'} to each actuated joint)"
    )
    console.print(f"gravity         {p.gravity:g} m/s^2;  ground friction coefficient {p.friction_coefficient:g}")


@app.command("demo")
def demo(
    out: Path = typer.Option(Path("out/demo"), help="Folder for the result files."),
    duration: float = typer.Option(1.0, help="Simulated time (s)."),
):
    """One-leg stance held by joint PD (the ankle is passive, so it topples) and a passive collapse."""
    from .control import JointPD, ZeroTorque
    from .model import rabbit
    from .sim import SimOptions, simulate

    m = rabbit()
    one_leg = np.array([np.pi / 2 + 0.01, 0.0, 0.0, -0.4, 0.8])  # swing leg lifted
    opts = SimOptions(max_step_time=duration + 1.0)
    stand = simulate(m, JointPD(one_leg[1:], 300.0, 30.0), one_leg, np.zeros(5), steps=1, t_max=duration, options=opts)
    fall = simulate(m, ZeroTorque(), one_leg, np.zeros(5), steps=1, t_max=duration, options=opts)
    out.mkdir(parents=True, exist_ok=True)
    stand.save(out / "standing")
    fall.save(out / "passive_fall")
    for name, r in (("one-leg stance, joint PD", stand), ("passive", fall)):
        rtf = r.end_time / max(r.meta["wall_time"], 1e-9)
        console.print(
            f"[bold]{name}[/]: {r.status}{' - ' + r.fall_reason if r.fall_reason else ''}; {r.steps} impact(s); "
            f"{len(r.t)} samples, {r.meta['wall_time'] * 1e3:.1f} ms wall ({rtf:.0f}x real time)"
        )
    console.print(f"results in {out}/")


def main():  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
