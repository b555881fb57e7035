"""Controllers by name: the registry that scenarios, the command line and :func:`hinfwalk.controller` build from.

Every controller type a scenario's ``[controller] type`` can name is an entry
of :data:`CONTROLLERS`: a name, its configuration class
(:mod:`hinfwalk.control.config`), what it measures, which synthesis it needs
and a builder. An unknown name is an error that lists the known ones (never a
silent fallback). A user adds a controller with :func:`register_controller`::

    from hinfwalk.control.config import ControllerConfig
    from hinfwalk.control.registry import register_controller

    def build_mine(gait, config, designs):
        return MyController(gait.model, gait, torque_limit=config.torque_limit)

    register_controller("mine", build_mine, summary="my controller", measures_velocities=True,
                        controller_class=MyController)

Builders have the signature ``build(gait, config, designs) -> Controller``:

* ``gait``: the :class:`~hinfwalk.gait.gait.Gait` (its ``model`` is the robot);
* ``config``: the entry's configuration (a :class:`~hinfwalk.control.config.ControllerConfig`);
* ``designs``: the synthesis cache (:class:`~hinfwalk.control.synthesis.Syntheses`),
  so that controllers sharing a synthesis compute it once.

A controller is a design: it holds no run-time data. Its initial state comes
from the run (:meth:`~hinfwalk.control.base.Controller.initial_state`, with the
observer's initial estimate passed to the simulation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .base import Controller, check_controller_class
from .config import (
    ControllerConfig,
    HZDConfig,
    OutputFeedbackConfig,
    StateFeedbackConfig,
    controller_config,
    register_config_class,
    unregister_config_class,
)
from .contact import ContactLimits
from .synthesis import Syntheses

__all__ = [
    "ControllerEntry",
    "CONTROLLERS",
    "register_controller",
    "unregister_controller",
    "controller_entry",
    "controller_names",
    "build_controller",
    "controller",
]


@dataclass(frozen=True)
class ControllerEntry:
    """One named controller type.

    Attributes
    ----------
    name : str
        The name scenarios use (``[controller] type``).
    build : callable
        ``build(gait, config, designs) -> Controller``.
    summary : str
        One line for listings.
    measures_velocities : bool
        True if it needs y = (q, dq); False if joint positions suffice.
    synthesis : str or None
        ``"state_feedback"``, ``"output_feedback"`` or None (no Riccati synthesis).
    config : type
        Its configuration class (:class:`~hinfwalk.control.config.ControllerConfig` or a subclass).
    """

    name: str
    build: Callable[..., Controller]
    summary: str
    measures_velocities: bool
    synthesis: str | None = None
    config: type = ControllerConfig


#: The registered controller types by name.
CONTROLLERS: dict[str, ControllerEntry] = {}


def register_controller(
    name: str,
    build: Callable[..., Controller],
    *,
    summary: str,
    measures_velocities: bool,
    synthesis: str | None = None,
    config: type = ControllerConfig,
    controller_class: type | None = None,
    replace: bool = False,
) -> ControllerEntry:
    """Add a controller type (see the module docstring).

    Parameters
    ----------
    name : str
        An identifier, the ``[controller] type`` of a scenario.
    build : callable
        ``build(gait, config, designs) -> Controller``.
    summary : str
        One line for ``hinfwalk control list``.
    measures_velocities : bool
        True if it needs y = (q, dq).
    synthesis : {None, "state_feedback", "output_feedback"}
        The Riccati synthesis it takes from the cache.
    config : type
        Its configuration class (default :class:`~hinfwalk.control.config.ControllerConfig`:
        the torque shaping only).
    controller_class : type, optional
        The class ``build`` returns: checked now (:func:`~hinfwalk.control.base.check_controller_class`),
        so that an incomplete controller fails at registration, not when first called.
    replace : bool
        Replace an entry of the same name.

    Returns
    -------
    ControllerEntry

    Raises
    ------
    ValueError
        If ``name`` is not an identifier, or is taken (unless ``replace``).
    TypeError
        If ``controller_class`` does not implement the controller interface.
    """
    if not name.isidentifier():
        raise ValueError(f"controller name must be an identifier (letters, digits, _); got {name!r}")
    if name in CONTROLLERS and not replace:
        raise ValueError(f"controller {name!r} is already registered (pass replace=True to replace it)")
    if synthesis not in (None, "state_feedback", "output_feedback"):
        raise ValueError(f"synthesis must be None, 'state_feedback' or 'output_feedback'; got {synthesis!r}")
    if controller_class is not None:
        check_controller_class(controller_class)
    register_config_class(name, config)
    entry = ControllerEntry(
        name=name,
        build=build,
        summary=summary,
        measures_velocities=measures_velocities,
        synthesis=synthesis,
        config=config,
    )
    CONTROLLERS[name] = entry
    return entry


def unregister_controller(name: str) -> None:
    """Remove a registered controller type (and its configuration class); unknown names are ignored.

    Parameters
    ----------
    name : str
    """
    if CONTROLLERS.pop(name, None) is not None:
        unregister_config_class(name)


def controller_names() -> list[str]:
    """The registered names, in registration order.

    Returns
    -------
    list of str
    """
    return list(CONTROLLERS)


def controller_entry(name: str) -> ControllerEntry:
    """The entry of ``name``.

    Parameters
    ----------
    name : str

    Returns
    -------
    ControllerEntry

    Raises
    ------
    ValueError
        Naming the unknown type and the registered ones.
    """
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"controller.type must be one of {', '.join(CONTROLLERS)}; got {name!r}") from None


def build_controller(
    gait, config: ControllerConfig, designs: Syntheses | None = None, initial_estimate=None
) -> Controller:
    """Build the controller a configuration describes, through its registry entry.

    Parameters
    ----------
    gait : Gait
        The orbit (its ``model`` is the robot).
    config : ControllerConfig
        A resolved configuration (its ``type`` names the entry).
    designs : Syntheses, optional
        The synthesis cache of ``gait`` (default: a fresh one, nothing shared).
    initial_estimate : array (2n,), optional
        Observer-based controllers: the observer's initial estimate.

    Returns
    -------
    Controller
    """
    entry = controller_entry(config.type)
    if designs is None:
        designs = Syntheses(gait)
    elif designs.gait is not gait:
        raise ValueError("designs must be the synthesis cache of this gait (Syntheses(gait))")
    return entry.build(gait, config, designs, initial_estimate=initial_estimate)


def controller(
    gait,
    type: str = "hinf_output_feedback",
    variant: str = "robust",
    *,
    designs: Syntheses | None = None,
    sample_time: float | None = None,
    **overrides,
) -> Controller:
    """A controller for ``gait`` by name: the front door's :func:`hinfwalk.controller`.

    Parameters
    ----------
    gait : Gait
        The orbit; its robot gives the robust torque limit and sizes ``sigma_y``.
    type : str
        A registered controller type (``hinfwalk control list``).
    variant : {"robust", "paper"}
        The named configuration (``"paper"``: section 5.4 exactly).
    designs : Syntheses, optional
        A synthesis cache of ``gait`` to share designs between controllers.
    sample_time : float, optional
        The sample time (s) the controller will run at (give the simulator the same): it sets the built-in
        observer substeps and the disturbance observer's rates (:mod:`hinfwalk.control.config`); None: 1 ms.
    **overrides
        Fields of the family's configuration (precedence over the variant's,
        :mod:`hinfwalk.control.config`).

    Returns
    -------
    Controller

    Raises
    ------
    TypeError
        If ``gait`` is a str (a gait's name: load it with :func:`hinfwalk.load_gait` first).
    """
    if isinstance(gait, str):
        raise TypeError(
            f"controller(gait, type, variant='robust', ...) takes the gait first (hinfwalk.load_gait({gait!r}) for a "
            f"shipped one), then the controller type; got the str {gait!r}"
        )
    return build_controller(gait, controller_config(type, gait, variant, sample_time=sample_time, **overrides), designs)


# ---- the shipped controllers -----------------------------------------------------------------
def _shaping(config: ControllerConfig) -> dict:
    """Torque shaping common to every controller: limit, impact-aware reference, contact-aware torque."""
    contact = (
        ContactLimits(mu_c=config.mu_c, f_min=config.f_min, torque_max=config.torque_limit)
        if config.contact_aware
        else None
    )
    return {"torque_limit": config.torque_limit, "blend": config.blend, "contact": contact}


def _observer_kw(config: OutputFeedbackConfig, initial_estimate) -> dict:
    return {"reference": config.reference, "initial_estimate": initial_estimate,
            "observer_substeps": config.observer_substeps, "initial_positions": config.initial_positions,
            "measurement_std": config.sigma_y, **_shaping(config)}  # fmt: skip


def _build_hzd(gait, config: HZDConfig, designs, initial_estimate=None):
    from .hzd import HZDController

    return HZDController(gait.model, gait, kp=config.kp, kd=config.kd, blend_from=config.blend_from, **_shaping(config))


def _build_state_feedback(gait, config: StateFeedbackConfig, designs, initial_estimate=None):
    from .state_feedback import HinfStateFeedback

    return HinfStateFeedback(
        gait.model, gait, designs.state_feedback(config), blend_from=config.blend_from, **_shaping(config)
    )


def _build_output_feedback(gait, config: OutputFeedbackConfig, designs, initial_estimate=None):
    from .output_feedback import HinfOutputFeedback

    sy = config.speed_yield.scales() if config.speed_yield is not None else None
    return HinfOutputFeedback(
        gait.model, gait, designs.output_feedback(config), speed_yield=sy, **_observer_kw(config, initial_estimate)
    )


def _build_pd_luenberger(gait, config: OutputFeedbackConfig, designs, initial_estimate=None):
    from .output_feedback import PDLuenberger, pd_luenberger_gains

    d = designs.output_feedback(config)
    return PDLuenberger(gait.model, gait, d, gains=pd_luenberger_gains(d), **_observer_kw(config, initial_estimate))


register_controller(
    "hinf_output_feedback", _build_output_feedback,
    summary="H-inf output feedback from joint positions (observer (17), law (73), section 4)",
    measures_velocities=False, synthesis="output_feedback", config=OutputFeedbackConfig,
)  # fmt: skip
register_controller(
    "hinf_state_feedback", _build_state_feedback, summary="H-inf state feedback (16), full state measured",
    measures_velocities=True, synthesis="state_feedback", config=StateFeedbackConfig,
)  # fmt: skip
register_controller(
    "pd_luenberger", _build_pd_luenberger,
    summary="PD + Luenberger observer: the step averages (91), (92) of the H-inf gains",
    measures_velocities=False, synthesis="output_feedback", config=OutputFeedbackConfig,
)  # fmt: skip
register_controller(
    "hzd",
    _build_hzd,
    summary="HZD input-output linearization with PD on eta (the baseline)",
    measures_velocities=True,
    config=HZDConfig,
)
