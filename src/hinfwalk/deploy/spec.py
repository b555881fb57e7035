"""Export by name: a controller type and variant on a robot's shipped gait, or a scenario's controller."""

from __future__ import annotations

from pathlib import Path

from .export import ExportedController, ExportError, default_c_name, export_controller

__all__ = ["export", "DEFAULT_CONTROLLER", "DEFAULT_VARIANT"]

#: The controller type exported when none is named.
DEFAULT_CONTROLLER = "hinf_output_feedback"
#: The variant exported when none is named.
DEFAULT_VARIANT = "robust"


def export(
    controller: str | None = None,
    variant: str | None = None,
    *,
    robot: str | None = None,
    scenario=None,
    out: str | Path,
    name: str | None = None,
    sample_time: float | None = None,
    designs=None,
    **options,
) -> ExportedController:
    """Build a controller through the registry (or a scenario) and export it
    (:func:`~hinfwalk.deploy.export.export_controller`).

    Parameters
    ----------
    controller : str, optional
        A registered controller type (``hinfwalk control list``); default
        :data:`DEFAULT_CONTROLLER`, or the scenario's.
    variant : {"paper", "robust"}, optional
        The named configuration; default :data:`DEFAULT_VARIANT`, or the scenario's.
    robot : str, optional
        A shipped robot with a shipped gait (default ``"rabbit"``); not with ``scenario``.
    scenario : str, Path or Scenario, optional
        A scenario (a shipped name, a TOML file or a loaded one): its robot,
        gait, controller settings, initial estimate and sample time.
    out : path
        The folder to write.
    name : str, optional
        The C prefix (default ``<robot>_<type>_<variant>``, or ``<scenario>_<type>``).
    sample_time : float, optional
        Default sample time (s); default the scenario's, else 1 ms.
    designs : Syntheses, optional
        The synthesis cache of the gait, to share syntheses (:class:`hinfwalk.control.synthesis.Syntheses`).
    **options
        Passed to :func:`~hinfwalk.deploy.export.export_controller`
        (``torque_limit``, ``position_margin``, ...).

    Returns
    -------
    ExportedController

    Raises
    ------
    ExportError
        Naming the argument that is wrong (an unknown type, variant, robot or scenario).
    """
    from ..control.registry import controller_entry

    if robot is not None and scenario is not None:
        raise ExportError("give robot or scenario, not both (a scenario names its robot)")
    if variant is not None and variant not in ("paper", "robust"):
        raise ExportError(f"variant must be 'paper' or 'robust'; got {variant!r}")
    if controller is not None:
        try:
            controller_entry(controller)
        except ValueError as exc:
            raise ExportError(str(exc)) from None
    if scenario is not None:
        return _export_scenario(
            scenario, controller, variant, out=out, name=name, sample_time=sample_time, designs=designs, **options
        )
    return _export_robot(
        robot or "rabbit",
        controller or DEFAULT_CONTROLLER,
        variant or DEFAULT_VARIANT,
        out=out,
        name=name,
        sample_time=sample_time,
        designs=designs,
        **options,
    )


def _export_robot(robot, controller, variant, *, out, name, sample_time, designs, **options):
    from ..control.config import controller_config
    from ..control.registry import build_controller, controller_entry
    from ..gait import load as load_gait
    from ..gait import shipped_gaits
    from ..model import load as load_model

    try:
        model = load_model(robot)
    except (ValueError, OSError) as exc:
        raise ExportError(f"robot: {exc}") from None
    robot_name = model.description.name
    if robot_name not in shipped_gaits():
        raise ExportError(
            f"robot {robot!r} has no shipped gait (shipped: {', '.join(shipped_gaits())}); export a scenario that "
            "names a gait file"
        )
    gait = load_gait(robot_name)
    config = controller_config(controller, gait, variant)
    ctrl = build_controller(gait, config, designs)
    design = {**config.to_table(), "summary": controller_entry(controller).summary}
    return export_controller(
        ctrl,
        gait,
        out,
        name=name or default_c_name(robot_name, controller, variant),
        sample_time=sample_time if sample_time is not None else 1e-3,
        design=design,
        **options,
    )


def _export_scenario(scenario, controller, variant, *, out, name, sample_time, designs, **options):
    from ..control.config import retype_table
    from ..control.registry import controller_entry
    from ..control.synthesis import Syntheses
    from ..experiments.runner import build, scenario_gait
    from ..experiments.schema import Scenario, ScenarioError, load_scenario, scenario_from_dict

    try:
        sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        changes = {k: v for k, v in (("type", controller), ("variant", variant)) if v is not None}
        if changes:
            cfg = sc.controller
            if variant is not None and variant != cfg.variant:
                cfg = cfg.with_variant(variant, sc.robot_description())
            table = retype_table(cfg.model_dump(), controller) if controller is not None else cfg.model_dump()
            sc = scenario_from_dict({**sc.model_dump(), "controller": table}, f"{sc.name} with {changes}")
        designs = designs if designs is not None else Syntheses(scenario_gait(sc))
        ctrl, *_ = build(sc, designs)
    except (ScenarioError, ValueError, OSError) as exc:
        raise ExportError(f"scenario: {exc}") from None
    resolved = sc.controller
    design = {**resolved.to_table(), "scenario": sc.name, "summary": controller_entry(resolved.type).summary}
    return export_controller(
        ctrl,
        designs.gait,
        out,
        name=name or default_c_name(sc.name, resolved.type),
        sample_time=sample_time if sample_time is not None else sc.sample_time,
        design=design,
        **options,
    )
