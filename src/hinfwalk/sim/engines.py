"""One entry point for every engine: :func:`simulate` and :func:`simulator`, with the engines by name in
:data:`ENGINES`.

``engine="rigid"`` is hinfwalk's hybrid simulator (:class:`~hinfwalk.sim.simulator.Simulator`:
rigid impacts located to 1e-11 s, a whole controller sample compiled to C);
``engine="mujoco"`` runs the same sampled loop on MuJoCo's soft contact
(:class:`~hinfwalk.sim.mujoco.MuJoCoSimulator`, imported only when asked for).
Both give the same :class:`~hinfwalk.sim.result.SimResult`, and both run
batches (``run_batch``: many runs advanced together, each bit for bit its
single run).
"""

from __future__ import annotations

import importlib
from typing import Callable

import numpy as np

from ..control.base import Controller

__all__ = ["ENGINES", "simulate", "simulator", "engine_class"]

#: Engine name -> (module, class); the classes take ``(model, controller, **settings)``.
ENGINES: dict[str, tuple[str, str]] = {
    "rigid": ("hinfwalk.sim.simulator", "Simulator"),
    "mujoco": ("hinfwalk.sim.mujoco", "MuJoCoSimulator"),
}


def engine_class(engine: str) -> type:
    """The simulator class of an engine name.

    Parameters
    ----------
    engine : str
        A key of :data:`ENGINES`.

    Returns
    -------
    type

    Raises
    ------
    ValueError
        Naming the known engines.
    """
    try:
        module, name = ENGINES[engine]
    except (KeyError, TypeError):
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}") from None
    return getattr(importlib.import_module(module), name)


def simulator(controller: Controller, *, engine: str = "rigid", model=None, **settings):
    """A simulator of ``controller`` on an engine, built once and run many times (``run``, ``run_batch``).

    Parameters
    ----------
    controller : Controller
        The controller; its ``model`` is the plant unless ``model`` is given.
    engine : {"rigid", "mujoco"}
        :data:`ENGINES`.
    model : HybridBipedModel, optional
        The simulated robot (a model mismatch, or a model-free controller such as
        :class:`~hinfwalk.control.ZeroTorque`).
    **settings
        The engine's settings: ``sample_time``, ``sensor``, ``disturbance``,
        ``terrain``, ``options`` (both); ``mode`` (rigid); ``contact``,
        ``torque_limit``, ``timestep`` (MuJoCo).

    Returns
    -------
    Simulator or MuJoCoSimulator

    Raises
    ------
    ValueError
        For an unknown engine, or a controller without a model when none is given.
    """
    if not isinstance(controller, Controller):
        raise TypeError(f"controller must be a hinfwalk.control.Controller, got {type(controller).__name__}")
    plant = model if model is not None else getattr(controller, "model", None)
    if plant is None:
        raise ValueError(
            f"controller {controller.name!r} does not know its robot: pass model= (e.g. hinfwalk.load_robot('rabbit'))"
        )
    return engine_class(engine)(plant, controller, **settings)


def simulate(
    controller: Controller,
    initial_state,
    *,
    steps: int = 10,
    engine: str = "rigid",
    model=None,
    t_max: float | None = None,
    seed: int = 0,
    z0=None,
    progress: Callable[[float, int], None] | None = None,
    estimate=None,
    **settings,
):
    """Simulate the closed loop of ``controller`` from ``initial_state`` for ``steps`` steps (or until a fall).

    Parameters
    ----------
    controller : Controller
        E.g. ``hinfwalk.controller(gait, "hinf_output_feedback")``.
    initial_state : (q0, dq0)
        The plant's initial state (single support, stance foot at the
        origin), e.g. ``gait.initial_state()`` or ``gait.deviated_initial_state(0.05)``.
    steps : int
        Impacts after which the run is complete (>= 0).
    engine : {"rigid", "mujoco"}
        The simulator (:data:`ENGINES`).
    model : HybridBipedModel, optional
        The simulated robot; default the controller's.
    t_max : float, optional
        Time limit (s); default ``2 * steps + 2``.
    seed : int
        Seed of the sensor noise.
    z0 : array_like, optional
        The controller's initial state (default: its ``initial_state`` from the first measurement).
    progress : callable, optional
        ``progress(t, steps_done)``.
    estimate : array (2n,), optional
        An observer-based controller's initial state estimate (rad, rad/s) for this run
        (default: the one it was built with, the nominal post-impact state).
    **settings
        The engine's settings (:func:`simulator`): ``sample_time``, ``sensor``,
        ``disturbance``, ``terrain``, ``options``, ...

    Returns
    -------
    SimResult
        With named diagnostics (``run.diagnostics["qp_correction"]``).

    Examples
    --------
    >>> import hinfwalk as hw                                                # doctest: +SKIP
    >>> gait = hw.load_gait("rabbit")                                        # doctest: +SKIP
    >>> run = hw.simulate(hw.controller(gait), gait.initial_state(), steps=4)  # doctest: +SKIP
    """
    try:
        q0, dq0 = initial_state
    except (TypeError, ValueError):
        raise ValueError("initial_state must be a pair (q0, dq0) of arrays, e.g. gait.initial_state()") from None
    sim = simulator(controller, engine=engine, model=model, **settings)
    return sim.run(
        np.asarray(q0, dtype=float),
        np.asarray(dq0, dtype=float),
        steps=steps,
        t_max=t_max,
        seed=seed,
        z0=z0,
        progress=progress,
        estimate=estimate,
    )
