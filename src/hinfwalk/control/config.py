"""One configuration per controller family, and the one precedence rule that fills it.

A configuration is a frozen, validated pydantic model: everything that builds a
controller of its family. A scenario's ``[controller]`` table validates into
it (an unknown key, a wrong type or an out-of-range value is an error naming
the field), and so do the keyword arguments of :func:`hinfwalk.controller`.

=====================  ==========================================  ============================
family                 controller types                            configuration
=====================  ==========================================  ============================
HZD                    ``hzd``                                     :class:`HZDConfig`
H-inf state feedback   ``hinf_state_feedback``                     :class:`StateFeedbackConfig`
observer-based         ``hinf_output_feedback``, ``pd_luenberger``  :class:`OutputFeedbackConfig`
=====================  ==========================================  ============================

Every configuration shares the torque shaping of :class:`ControllerConfig`
(impact-aware reference, contact-aware torque, torque limit); a user's
controller (:func:`hinfwalk.control.registry.register_controller`) may use the
base class itself or a subclass of its own.

Precedence
----------
A field takes the first value found, in this order (:func:`resolve_table`, the
only place where it is implemented):

    argument  >  scenario  >  variant  >  robot  >  built-in

* **argument**: a keyword of :func:`controller_config` / :func:`hinfwalk.controller`;
* **scenario**: the ``[controller]`` table of a scenario file;
* **variant**: the named configuration, ``variant = "robust"`` (the default) or
  ``"paper"`` (:data:`VARIANT_VALUES`);
* **robot**: what the robot's description says (its motor limit
  ``actuators.torque_limit``); the robot also sizes ``sigma_y`` (one value per
  coordinate) and names the disturbance channels a configuration may use;
* **built-in**: the field's default (:data:`DEFAULT_EPS`, ... and, for the
  observer substeps, one per 2 ms of the sample).

The controller's sample time also acts on a disturbance observer that states
the sample time its rates are for (``disturbance_observer.sample_time``; the
robust variant: 1 ms): at a longer sample h each force or moment rate is
divided by sqrt(h / sample_time), so that the estimate may change per sample
as much as it does at that sample time (a continuous-time filter tuned for
1 ms samples is too fast for 30 ms ones: the robust output feedback walked
21 ms samples with the 1 ms rates, 32 ms with the scaled ones);
:func:`resolve_table` writes the scaled rates and h into the configuration.

The variants
------------
* ``paper``: the design of the paper's section 5.4 exactly (gamma = 1e4,
  eps = 1e-3, rho = (1, 200, 10), rho3 = 100, the impact map's jump, no
  impact-aware reference, no contact-aware torque, no torque limit);
* ``robust``: hinfwalk's robust default (impact-aware reference over half the
  step, the blended jump with the steady jump weight, contact-aware torque
  within the robot's motor limit (RABBIT: 150 N m), speed regulation
  rho = (10, 200, 3); for the observer-based controllers a
  disturbance-estimating observer (a hip force, x and y, random walks of
  1000 N/sqrt(s), a torso moment, 50 N m/sqrt(s), and the impact map's
  restitution error, 5 % per impact), the nominal state on the zero-dynamics
  surface with the orbit's speed as a floor, the estimate's positions
  from the first measurement and, for the H-inf output feedback, a speed loop
  that yields to an estimated forward hip force or impact-map error
  (:class:`SpeedYieldConfig`); for the full-state ones the reference restarted
  from the impact map's prediction). The measurements behind these numbers
  are in ARCHITECTURE.md.

In a table, ``false`` switches an optional part off (``blend``,
``torque_limit``, ``disturbance_observer``); in the configuration an off part
is None, and :meth:`ControllerConfig.to_table` writes it back as ``false``
(so that a dumped configuration validates to itself).

A configuration remembers which fields its table (or the arguments) gave
(pydantic's ``model_fields_set``); :meth:`ControllerConfig.to_table` with
``explicit_only=True`` writes only those, and that is how a scenario saves its
controller: loaded again for another robot or sample time, the other fields
follow the precedence rule again (the robot's motor limit, the observer
substeps of the new sample time), as they would from the scenario file.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_serializer, model_validator

from .disturbance_observer import IMPACT_CHANNEL, DisturbanceModel

__all__ = [
    "ControllerConfig",
    "HZDConfig",
    "StateFeedbackConfig",
    "OutputFeedbackConfig",
    "DisturbanceObserverConfig",
    "SpeedYieldConfig",
    "VARIANT_VALUES",
    "VARIANT_NAMES",
    "controller_config",
    "resolve_table",
    "config_class",
    "retype_table",
    "DEFAULT_RHO",
    "DEFAULT_EPS",
    "DEFAULT_GAMMA",
    "DEFAULT_RHO3",
    "DEFAULT_SIGMA_Y",
    "DEFAULT_GRID",
    "DEFAULT_TYPE",
    "RHO_MAX",
]

#: Output weights (rho0, rho1, rho2) of (73), section 5.4.
DEFAULT_RHO = (1.0, 200.0, 10.0)
#: epsilon of (16), (17), section 5.4.
DEFAULT_EPS = 1e-3
#: Attenuation level, section 5.4.
DEFAULT_GAMMA = 1e4
#: Weight of (77) (the paper's (81) names rho1; section 5.4 sets rho3 = 100).
DEFAULT_RHO3 = 100.0
#: Unit (rad) of the measurement disturbance w_y: a 1 mrad encoder (the paper's 1 rad gives an observer slower
#: than a step).
DEFAULT_SIGMA_Y = 1e-3
#: Grid points of the linearizations along the period.
DEFAULT_GRID = 1000
#: The controller type when none is named.
DEFAULT_TYPE = "hinf_output_feedback"
#: Largest weight rho_i of (73) a configuration accepts (larger makes (16) escape to infinity).
RHO_MAX = 1e4
#: The named configurations.
VARIANT_NAMES = ("robust", "paper")

#: The type -> configuration class table (filled by the classes and by ``register_controller``).
_CLASSES: dict[str, type] = {}


def _false_or_number(v, name: str, low: float, high: float, allowed: str):
    """``false``/None (off) or a number in (low, high]; returns None for off."""
    if v is None or v is False:
        return None
    if v is True or not isinstance(v, (int, float)) or not math.isfinite(v) or not (low < v <= high):
        raise ValueError(f"{name} must be {allowed}; got {v!r}")
    return float(v)


def _finite(v, name: str):
    if v is not None and not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number; got {v}")
    return v


class DisturbanceObserverConfig(BaseModel):
    """``[controller.disturbance_observer]``: estimate a persistent disturbance
    (:mod:`hinfwalk.control.disturbance_observer`).

    ``channels`` maps a channel (``hinfwalk.model.channels``: hip_force_x,
    hip_force_y, torso_moment, ankle_moment, torque:<joint>, generalized:<i>;
    and ``impact_map``, the restitution error) to its rate, the random-walk
    intensity the observer assumes (N/sqrt(s) for a force, N m/sqrt(s) for a
    moment or torque, a fraction per impact for ``impact_map``): larger is
    faster and noisier. Observer-based controllers only.

    Attributes
    ----------
    channels : dict of str to float
        Channel -> rate (unit/sqrt(s)), at least one; each rate in (0, 1e7].
    time_constant : float
        Correlation time (s) of the disturbance, > 0; ``inf`` (the default): a random walk (constant forces).
    at_impact : {"keep", "reset"}
        The estimate across an impact: kept (mapped through the channels' impact map) or reset to 0.
    sample_time : float or None
        The controller sample time (s) the rates are stated for: a controller sampled slower (h) divides each
        force and moment rate by sqrt(h / sample_time) (:func:`scaled_to_sample_time`); None: the rates hold at
        every sample time.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, ser_json_inf_nan="constants")

    channels: dict[str, float] = Field(
        min_length=1, description="channel -> rate (unit/sqrt(s)), e.g. {hip_force_x = 300.0}"
    )
    time_constant: float = Field(
        math.inf, gt=0.0, description="s; the disturbance's correlation time (inf: a random walk, constant forces)"
    )
    at_impact: Literal["keep", "reset"] = Field(
        "keep",
        description="the estimate across an impact: kept (mapped through the channels' impact map) or reset to 0",
    )
    sample_time: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        description="s; the controller sample time the rates are stated for (a slower controller divides the force "
        "and moment rates by sqrt(h / sample_time)); None: the rates at every sample time",
    )

    @field_validator("channels")
    @classmethod
    def _rates(cls, v):
        for name, r in v.items():
            if not (math.isfinite(r) and 0 < r <= 1e7):
                raise ValueError(f"the rate of channel {name!r} must be in (0, 1e7] (unit/sqrt(s)); got {r!r}")
        return v

    def scaled_to_sample_time(self, h: float) -> DisturbanceObserverConfig:
        r"""This configuration for a controller sampled every ``h`` seconds.

        With :attr:`sample_time` set and ``h`` longer, every rate but the impact map's (a fraction per impact)
        is scaled so that the random walk's increment over one sample stays what it is over one
        :attr:`sample_time`:

        .. math::

            r(h) = r \sqrt{h_0 / h}, \qquad r(h) \sqrt{h} = r \sqrt{h_0}.

        Parameters
        ----------
        h : float
            The controller's sample time (s).

        Returns
        -------
        DisturbanceObserverConfig
            Itself when nothing changes (no :attr:`sample_time`, or ``h`` not longer); else a copy with the
            scaled rates and ``sample_time = h``.
        """
        h0 = self.sample_time
        if h0 is None or not h > h0 * (1 + 1e-12):
            return self
        factor = math.sqrt(h0 / h)
        channels = {k: (v if k == IMPACT_CHANNEL else v * factor) for k, v in self.channels.items()}
        return self.model_copy(update={"channels": channels, "sample_time": float(h)})

    def model(self) -> DisturbanceModel:
        """The :class:`~hinfwalk.control.disturbance_observer.DisturbanceModel` this describes (the impact-map state
        last).

        Returns
        -------
        DisturbanceModel
        """
        items = sorted(self.channels.items(), key=lambda kv: kv[0] == IMPACT_CHANNEL)
        return DisturbanceModel(
            tuple(k for k, _ in items), tuple(float(v) for _, v in items), float(self.time_constant), self.at_impact
        )


#: The disturbance-observer channels the speed loop may yield to (:class:`SpeedYieldConfig`).
SPEED_YIELD_CHANNELS = ("hip_force_x", IMPACT_CHANNEL)


class SpeedYieldConfig(BaseModel):
    r"""``[controller.speed_yield]``: the H-infinity output feedback's speed loop yields to an estimated persistent
    disturbance that feeds the walk energy (:class:`~hinfwalk.control.output_feedback.SpeedYield`).

    With the estimate :math:`\hat d` of the disturbance observer, the speed column :math:`k_I(t)` of the
    transverse gain becomes

    .. math::

        k_I^{\mathrm{eff}} = \alpha\, k_I(t) + (1 - \alpha)\, \bar k_I, \qquad
        \alpha = \Big(1 + \big(\max(\hat f_x, 0) / f_0\big)^2 + (\hat\kappa / \kappa_0)^2\Big)^{-1},

    :math:`\bar k_I` the gain's mean over the period (the PD + Luenberger's constant speed gain),
    :math:`\hat f_x` the forward hip force, :math:`\hat\kappa` the impact-map error; a channel left out does not
    enter. On the orbit (:math:`\hat d = 0`) the law is the design's. PD + Luenberger: no effect (its gain is the
    mean already).

    Attributes
    ----------
    hip_force_x : float or None
        f_0 (N), in (0, 1e5]: the forward hip force at which the speed loop is half yielded; None: not used.
    impact_map : float or None
        kappa_0 (a fraction of the post-impact velocity), in (0, 10]; None: not used.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    hip_force_x: float | None = Field(
        None, gt=0.0, le=1e5, description="N; the forward hip force at which the speed loop is half yielded"
    )
    impact_map: float | None = Field(
        None, gt=0.0, le=10.0, description="the impact-map error (fraction) at which the speed loop is half yielded"
    )

    @model_validator(mode="after")
    def _some(self):
        if self.hip_force_x is None and self.impact_map is None:
            raise ValueError("speed_yield needs hip_force_x (N) or impact_map (a fraction), or false for none")
        return self

    def scales(self) -> dict[str, float]:
        """Channel -> scale of the channels that enter.

        Returns
        -------
        dict of str to float
        """
        return {k: float(v) for k, v in (("hip_force_x", self.hip_force_x), (IMPACT_CHANNEL, self.impact_map)) if v}


#: What each named configuration sets (the "variant" layer of the precedence rule). The robust torque limit
#: is absent on purpose: the robot's motor limit (the "robot" layer) shows through.
VARIANT_VALUES: dict[str, dict[str, Any]] = {
    "paper": {
        "gamma": DEFAULT_GAMMA, "rho": DEFAULT_RHO, "rho3": DEFAULT_RHO3, "sigma_c": 1.0, "jump": "impact",
        "terminal": "eps", "blend": None, "contact_aware": False, "torque_limit": None, "reference": "phase",
        "blend_from": "measurement", "initial_positions": "nominal", "disturbance_observer": None,
        "speed_yield": None,
    },
    "robust": {
        "gamma": DEFAULT_GAMMA, "rho": (10.0, 200.0, 3.0), "rho3": DEFAULT_RHO3, "sigma_c": 1.0, "jump": "blended",
        "terminal": "steady", "blend": 0.5, "contact_aware": True, "reference": "surface_floor",
        "blend_from": "prediction", "initial_positions": "measured",
        "disturbance_observer": DisturbanceObserverConfig(
            channels={"hip_force_x": 1000.0, "hip_force_y": 1000.0, "torso_moment": 50.0, "impact_map": 0.05},
            sample_time=1e-3,
        ),
        "speed_yield": SpeedYieldConfig(hip_force_x=10.0, impact_map=0.1),
    },
}  # fmt: skip

#: Fields a table may switch off with ``false`` (None in the configuration).
_OFF_FIELDS = ("blend", "torque_limit", "disturbance_observer", "speed_yield")


class ControllerConfig(BaseModel):
    """What every controller is built from: its type, its variant and its torque shaping.

    The base of the family configurations (module docstring); validating a
    table against this class dispatches on ``type`` to its family's class.

    Attributes
    ----------
    type : str
        A registered controller type (:data:`hinfwalk.control.registry.CONTROLLERS`).
    variant : {"robust", "paper"}
        The named configuration the unset fields came from.
    blend : float or None
        Impact-aware reference: the share of the step, in (0, 1], over which
        the post-impact output blends into the virtual constraint; None: off.
    contact_aware : bool
        Replace the command by the nearest torque that keeps the stance foot
        pressing and inside the friction cone ``mu_c`` (:mod:`hinfwalk.control.contact`).
    mu_c : float
        Friction ratio |F_x/F_y| the contact-aware torque allows, in (0, 10).
    f_min : float
        Smallest normal force (N) the contact-aware torque allows, in [0, 1e4].
    torque_limit : float or None
        Limit of each joint torque (N m), in (0, 1000]; None: none.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, ser_json_inf_nan="constants")

    #: The controller types of this family (empty: any registered type).
    TYPES: ClassVar[tuple] = ()

    type: str = Field(DEFAULT_TYPE, description="a registered controller (hinfwalk control list)")
    variant: Literal["robust", "paper"] = Field("paper", description="named configuration the unset fields came from")
    blend: float | None = Field(
        None, description="impact-aware reference: share of the step, in (0, 1], over which it blends; false: off"
    )
    contact_aware: bool = Field(
        False, description="replace the command by the nearest torque that keeps the stance foot on the ground"
    )
    mu_c: float = Field(
        0.45, gt=0, description="friction ratio the contact-aware torque allows (below the ground's mu)"
    )
    f_min: float = Field(40.0, ge=0, le=1e4, description="smallest normal force (N) the contact-aware torque allows")
    torque_limit: float | None = Field(None, description="limit of each joint torque (N m), in (0, 1000]; false: none")

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for name in cls.__dict__.get("TYPES", ()):
            _CLASSES[name] = cls

    @model_validator(mode="wrap")
    @classmethod
    def _dispatch(cls, data, handler):
        # a table validated against the base class becomes its family's configuration
        if cls is ControllerConfig and isinstance(data, dict):
            sub = config_class(data.get("type", DEFAULT_TYPE))
            if sub is not ControllerConfig:
                return sub.model_validate(data)
        return handler(data)

    @model_serializer(mode="wrap")
    def _serialize(self, handler):
        out = handler(self)
        for name in _OFF_FIELDS:
            if name in out and out[name] is None:
                out[name] = False  # a table's "off" (None would mean "unset": the variant's value)
        return out

    @field_validator("type")
    @classmethod
    def _type(cls, v):
        owner = config_class(v)  # an unknown name is an error listing the registered ones
        if cls is not ControllerConfig and owner is not cls:
            mine = [k for k, c in _CLASSES.items() if c is cls]
            raise ValueError(
                f"type must be one of {', '.join(mine)} for {cls.__name__}; got {v!r} (configured by {owner.__name__})"
            )
        return v

    @field_validator("blend", mode="before")
    @classmethod
    def _blend(cls, v):
        return _false_or_number(v, "blend", 0.0, 1.0, "a share of the step in (0, 1], or false (off)")

    @field_validator("torque_limit", mode="before")
    @classmethod
    def _limit(cls, v):
        return _false_or_number(v, "torque_limit", 0.0, 1000.0, "a torque in (0, 1000] N m, or false (none)")

    @field_validator("mu_c")
    @classmethod
    def _mu_c(cls, v):
        _finite(v, "mu_c")
        if not v < 10.0:
            raise ValueError(f"mu_c must be in (0, 10) and below the ground's friction coefficient; got {v}")
        return v

    @field_validator("f_min")
    @classmethod
    def _f_min(cls, v):
        return _finite(v, "f_min")

    # -- constructors ------------------------------------------------------------------------
    @classmethod
    def paper(cls, robot=None, **overrides) -> "ControllerConfig":
        """The paper's configuration of this family for ``robot`` (see :func:`controller_config`).

        Parameters
        ----------
        robot : str, RobotDescription, model or Gait, optional
            Sizes ``sigma_y`` and checks the disturbance channels.
        **overrides
            Fields that take precedence over the variant's.

        Returns
        -------
        ControllerConfig
        """
        return controller_config(overrides.pop("type", cls._default_type()), robot, "paper", **overrides)

    @classmethod
    def robust(cls, robot=None, **overrides) -> "ControllerConfig":
        """hinfwalk's robust configuration of this family for ``robot`` (its motor limit included).

        Parameters
        ----------
        robot : str, RobotDescription, model or Gait, optional
            Gives the torque limit, sizes ``sigma_y`` and checks the channels.
        **overrides
            Fields that take precedence over the variant's.

        Returns
        -------
        ControllerConfig
        """
        return controller_config(overrides.pop("type", cls._default_type()), robot, "robust", **overrides)

    @classmethod
    def _default_type(cls) -> str:
        return cls.TYPES[0] if cls.TYPES else DEFAULT_TYPE

    # -- views ---------------------------------------------------------------------------------
    def synthesis_key(self) -> tuple | None:
        """A hashable key of the synthesis this configuration needs (None: no Riccati synthesis).

        Two configurations with the same key share one design
        (:class:`hinfwalk.control.synthesis.Syntheses`).

        Returns
        -------
        tuple or None
        """
        return None

    @classmethod
    def from_table(cls, table: dict, robot=None, sample_time: float | None = None) -> "ControllerConfig":
        """Validate a ``[controller]`` table, filled by the precedence rule (:func:`resolve_table`).

        The fields the table gives are the configuration's explicit fields
        (:meth:`to_table` with ``explicit_only``).

        Parameters
        ----------
        table : dict
            ``type``, ``variant`` and any fields (None: unset).
        robot : optional
            The robot layer.
        sample_time : float, optional
            The controller's sample time (s).

        Returns
        -------
        ControllerConfig
            An instance of the family's class.
        """
        filled = resolve_table(table, robot, sample_time)
        cfg = ControllerConfig.model_validate(filled) if cls is ControllerConfig else cls.model_validate(filled)
        given = {k for k, v in table.items() if v is not None and k in type(cfg).model_fields} | {"type", "variant"}
        object.__setattr__(cfg, "__pydantic_fields_set__", given)
        return cfg

    def to_table(self, *, explicit_only: bool = False) -> dict:
        """The configuration as a scenario's ``[controller]`` table (``false`` for an off part; JSON types).

        Parameters
        ----------
        explicit_only : bool
            Only ``type``, ``variant`` and the fields the table or the
            arguments gave (the others follow the precedence rule when the
            table is validated again); default every field.

        Returns
        -------
        dict
        """
        out = self.model_dump(mode="json")
        if explicit_only:
            keep = self.model_fields_set | {"type", "variant"}
            out = {k: v for k, v in out.items() if k in keep}
        return out

    def with_(self, **changes) -> "ControllerConfig":
        """A validated copy with some fields changed (the family may change with ``type``).

        Parameters
        ----------
        **changes
            Field values.

        Returns
        -------
        ControllerConfig
        """
        cfg = ControllerConfig.model_validate({**self.model_dump(), **changes})
        object.__setattr__(
            cfg, "__pydantic_fields_set__", (self.model_fields_set | set(changes)) & set(type(cfg).model_fields)
        )
        return cfg

    def with_variant(self, variant: str, robot=None) -> "ControllerConfig":
        """This configuration with every field a variant governs taken from ``variant`` (the others kept).

        Parameters
        ----------
        variant : {"robust", "paper"}
        robot : optional
            The robot (for the robust torque limit).

        Returns
        -------
        ControllerConfig
        """
        keep = {k: v for k, v in self.to_table(explicit_only=True).items() if k not in VARIANT_VALUES["paper"]}
        return ControllerConfig.from_table({**keep, "variant": variant}, robot)


class HZDConfig(ControllerConfig):
    """The HZD baseline: input-output linearization of eta plus PD (:class:`~hinfwalk.control.hzd.HZDController`).

    Attributes
    ----------
    type, variant, blend, contact_aware, mu_c, f_min, torque_limit
        As for :class:`ControllerConfig`.
    kp, kd : float
        PD gains on eta (1/s^2) and eta' (1/s), > 0.
    blend_from : {"measurement", "prediction"}
        Where the impact-aware reference restarts (:mod:`hinfwalk.control.reference`).
    """

    TYPES: ClassVar[tuple] = ("hzd",)

    type: str = "hzd"
    kp: float = Field(400.0, gt=0, description="HZD only: PD gain on eta")
    kd: float = Field(40.0, gt=0, description="HZD only: PD gain on eta'")
    blend_from: Literal["measurement", "prediction"] = Field(
        "measurement",
        description="restart the impact-aware reference from the first post-impact "
        "measurement, or from the impact map's prediction (soft impacts)",
    )

    @field_validator("kp", "kd")
    @classmethod
    def _gains(cls, v, info):
        return _finite(v, info.field_name)


class _RiccatiConfig(ControllerConfig):
    """Fields of the H-infinity syntheses (16), (17): the shared part of the state and output feedback."""

    gamma: float = Field(
        DEFAULT_GAMMA,
        gt=0,
        le=1e8,
        description="attenuation level, in (0, 1e8] (beyond, the design is the gamma = infinity one to round-off)",
    )
    eps: float = Field(DEFAULT_EPS, gt=0, le=1.0, description="epsilon of (16), (17)")
    rho: tuple[float, float, float] = Field(DEFAULT_RHO, description="(rho0, rho1, rho2) of (73)")
    jump: Literal["impact", "blended"] = Field(
        "impact", description="jump condition of (16): the impact map's, or for the blended reference"
    )
    terminal: Literal["eps", "steady"] = Field(
        "eps", description="jump weight of (16): eps I, or also the mid-step cost of what the blend discards"
    )
    channels: dict[str, float] | None = Field(
        None,
        description="the synthesis' disturbance w_c on named physical channels, channel -> scale "
        "(N or N m per unit of w); default every generalized force (the paper's B1)",
    )

    @field_validator("rho")
    @classmethod
    def _rho(cls, v):
        if any(not (0 < r <= RHO_MAX) for r in v):
            raise ValueError(
                f"every rho must be in (0, {RHO_MAX:g}]: larger weights make the Riccati equation (16) too stiff to "
                f"integrate (its solution escapes to infinity); got {v}"
            )
        return v

    @field_validator("gamma", "eps")
    @classmethod
    def _finite_weights(cls, v, info):
        return _finite(v, info.field_name)

    @field_validator("channels")
    @classmethod
    def _channel_scales(cls, v):
        if v is not None:
            if not v:
                raise ValueError("channels needs at least one channel (or leave it out: the paper's B1)")
            for name, sc in v.items():
                if not (math.isfinite(sc) and 0 < sc <= 1e6):
                    raise ValueError(
                        f"the scale of channel {name!r} must be in (0, 1e6] (N or N m per unit of w); got {sc!r}"
                    )
        return v

    @property
    def channel_spec(self) -> dict | None:
        """The synthesis' physical disturbance channels (name -> scale), or None (the paper's B1)."""
        return dict(self.channels) if self.channels else None

    def state_feedback_key(self) -> tuple:
        """The key of the transverse state feedback (16), (23) this configuration designs (Theorem 3).

        Returns
        -------
        tuple
        """
        ch = self.channel_spec
        return (
            "state_feedback",
            self.gamma,
            self.eps,
            tuple(self.rho),
            self.jump,
            self.terminal,
            None if ch is None else tuple(ch.items()),
        )


class StateFeedbackConfig(_RiccatiConfig):
    """The H-infinity state feedback of Theorem 3 (:class:`~hinfwalk.control.state_feedback.HinfStateFeedback`).

    Attributes
    ----------
    type, variant, blend, contact_aware, mu_c, f_min, torque_limit
        As for :class:`ControllerConfig`.
    gamma, eps : float
        Attenuation level, in (0, 1e8], and epsilon of (16), in (0, 1].
    rho : (float, float, float)
        Output weights (rho0, rho1, rho2) of (73).
    jump : {"impact", "blended"}
        Jump condition of (16): the impact map's (23), or the one for the blended reference.
    terminal : {"eps", "steady"}
        Jump weight of (16): eps I, or also the mid-step cost of what the blend discards.
    channels : dict or None
        The synthesis' disturbance on physical channels (name -> scale); None: the paper's B1.
    blend_from : {"measurement", "prediction"}
        Where the impact-aware reference restarts (:mod:`hinfwalk.control.reference`).
    """

    TYPES: ClassVar[tuple] = ("hinf_state_feedback",)

    type: str = "hinf_state_feedback"
    blend_from: Literal["measurement", "prediction"] = Field(
        "measurement",
        description="restart the impact-aware reference from the first post-impact "
        "measurement, or from the impact map's prediction (soft impacts)",
    )

    def synthesis_key(self) -> tuple:
        """The state feedback's key (:meth:`state_feedback_key`).

        Returns
        -------
        tuple
        """
        return self.state_feedback_key()


class OutputFeedbackConfig(_RiccatiConfig):
    """The observer-based controllers: H-infinity output feedback (Theorems 1, 4) and PD + Luenberger (89)-(92).

    Attributes
    ----------
    type, variant, blend, contact_aware, mu_c, f_min, torque_limit
        As for :class:`ControllerConfig`.
    gamma, eps, rho, jump, terminal, channels
        As for :class:`StateFeedbackConfig` (the transverse design Gamma*^s takes them too).
    rho3 : float
        Weight of (77), in (0, 1e6].
    sigma_y : tuple of float
        Unit (rad) of the measurement disturbance w_y, one per measured
        position (a single value when no robot sized it), each in (0, 10].
    sigma_c : float
        Unit (N m) of the generalized-force disturbance w_c in (16), (17), in (0, 1e4].
    reference : {"phase", "time", "surface", "surface_floor"}
        How the nominal state is taken (:class:`~hinfwalk.control.observer.ObserverBasedController`).
    observer_substeps : int
        RK4 substeps of the observer per sample, in [1, 100].
    initial_positions : {"nominal", "measured"}
        Where the estimate's positions start.
    disturbance_observer : DisturbanceObserverConfig or None
        Estimate a persistent disturbance on named channels; None: the paper's filter (17).
    speed_yield : SpeedYieldConfig or None
        The speed loop yields to an estimated forward hip force or impact-map error (needs those channels in
        ``disturbance_observer``); None: the design's gain at every estimate.
    """

    TYPES: ClassVar[tuple] = ("hinf_output_feedback", "pd_luenberger")

    type: str = "hinf_output_feedback"
    rho3: float = Field(DEFAULT_RHO3, gt=0, le=1e6, description="weight of (77)")
    sigma_y: tuple[float, ...] = Field(
        (DEFAULT_SIGMA_Y,),
        description="unit of the measurement disturbance w_y (rad), one value or one per generalized coordinate "
        "(q1 first)",
    )
    sigma_c: float = Field(
        1.0, gt=0, le=1e4, description="unit of the generalized-force disturbance w_c (N m) in (16), (17)"
    )
    reference: Literal["phase", "time", "surface", "surface_floor"] = Field(
        "phase",
        description="the nominal state at the estimated phase (phase), at the time since the "
        "impact (time), on the zero-dynamics surface at the estimated phase velocity (surface), "
        "or there but never slower than the orbit (surface_floor)",
    )
    observer_substeps: int = Field(
        1,
        ge=1,
        le=100,
        description="observer integration steps per sample; default one per 2 ms of the sample, at least 1 "
        "(an explicit step over a longer sample can diverge)",
    )
    initial_positions: Literal["nominal", "measured"] = Field(
        "nominal",
        description="the estimate's positions start at the initial estimate's "
        "(the paper's 5.4.1) or at the first measurement's",
    )
    disturbance_observer: DisturbanceObserverConfig | None = Field(
        None, description="estimate a persistent disturbance on named channels; false: the paper's filter (17)"
    )
    speed_yield: SpeedYieldConfig | None = Field(
        None,
        description="the speed loop yields to an estimated forward hip force or impact-map error, "
        "e.g. {hip_force_x = 10.0, impact_map = 0.1}; false: none",
    )

    @field_validator("sigma_y", mode="before")
    @classmethod
    def _sigma_tuple(cls, v):
        return (v,) if isinstance(v, (int, float)) and not isinstance(v, bool) else v

    @field_validator("sigma_y")
    @classmethod
    def _sigma(cls, v):
        if not v or any(not (0 < x <= 10.0) for x in v):
            raise ValueError(f"sigma_y must be in (0, 10] rad; got {v}")
        return v

    @field_validator("disturbance_observer", "speed_yield", mode="before")
    @classmethod
    def _off(cls, v):
        return None if v is False else v

    @model_validator(mode="after")
    def _yield_channels(self):
        if self.speed_yield is None:
            return self
        estimated = () if self.disturbance_observer is None else tuple(self.disturbance_observer.channels)
        missing = [c for c in self.speed_yield.scales() if c not in estimated]
        if missing:
            raise ValueError(
                f"speed_yield.{missing[0]}: the disturbance observer does not estimate {missing[0]!r} "
                f"(disturbance_observer.channels: {', '.join(estimated) or 'none'}); add it there or drop it here"
            )
        return self

    @field_validator("rho3", "sigma_c")
    @classmethod
    def _finite_of(cls, v, info):
        return _finite(v, info.field_name)

    @property
    def disturbance(self) -> DisturbanceModel | None:
        """The disturbance model of the observer (:class:`~hinfwalk.control.disturbance_observer.DisturbanceModel`),
        or None.
        """
        return None if self.disturbance_observer is None else self.disturbance_observer.model()

    def synthesis_key(self) -> tuple:
        """The key of the output-feedback synthesis (16), (17) (it includes the state feedback's).

        Returns
        -------
        tuple
        """
        dist = self.disturbance
        return (
            "output_feedback",
            self.state_feedback_key(),
            self.rho3,
            tuple(self.sigma_y),
            self.sigma_c,
            None if dist is None else dist.key(),
        )


def config_class(type_name: str) -> type:
    """The configuration class of a registered controller type.

    Parameters
    ----------
    type_name : str

    Returns
    -------
    type
        A subclass of :class:`ControllerConfig` (or the class itself).

    Raises
    ------
    ValueError
        Naming the unknown type and the registered ones.
    """
    try:
        return _CLASSES[type_name]
    except (KeyError, TypeError):
        raise ValueError(f"controller.type must be one of {', '.join(_CLASSES)}; got {type_name!r}") from None


def retype_table(table: dict, type_name: str) -> dict:
    """A controller table for another type: the fields its family has kept, the others left to the precedence rule.

    Parameters
    ----------
    table : dict
        A controller table (a dumped configuration, say).
    type_name : str
        The new type.

    Returns
    -------
    dict
    """
    fields = config_class(type_name).model_fields
    return {**{k: v for k, v in table.items() if k in fields}, "type": type_name}


def register_config_class(type_name: str, cls: type) -> None:
    """Make ``cls`` the configuration of ``type_name`` (what :func:`~hinfwalk.control.registry.register_controller`
    calls).

    Parameters
    ----------
    type_name : str
    cls : type
        :class:`ControllerConfig` or a subclass.
    """
    if not (isinstance(cls, type) and issubclass(cls, ControllerConfig)):
        raise TypeError(f"config must be hinfwalk.control.config.ControllerConfig or a subclass; got {cls!r}")
    _CLASSES[type_name] = cls


def unregister_config_class(type_name: str) -> None:
    """Forget the configuration of ``type_name`` (what :func:`~hinfwalk.control.registry.unregister_controller` calls).

    Parameters
    ----------
    type_name : str
    """
    _CLASSES.pop(type_name, None)


def _description(robot):
    """A robot's validated description from a name, a file, a description, a model or a gait (None stays None)."""
    if robot is None:
        return None
    from ..model.description import RobotDescription, load_description

    if isinstance(robot, RobotDescription):
        return robot
    for attr in ("description", "model"):
        inner = getattr(robot, attr, None)
        if inner is not None:
            return _description(inner)
    return load_description(robot) if isinstance(robot, str) or hasattr(robot, "__fspath__") else robot


def observer_substeps_for(sample_time: float | None) -> int:
    """The built-in observer substeps: one per 2 ms of the sample, at least 1.

    An explicit RK4 step longer than a few ms can diverge with a fast observer: the three-link biped's robust
    output feedback diverged within 15 ms at 5 and 10 ms samples with one substep (the rule was one substep up
    to 10 ms, tuned on RABBIT) and walks with one per 2 ms.

    Parameters
    ----------
    sample_time : float or None
        Controller sample time (s); None: 1 ms.

    Returns
    -------
    int
    """
    if sample_time is None or not isinstance(sample_time, (int, float)) or not sample_time > 0:
        return 1
    return max(1, math.ceil(sample_time / 0.002 - 1e-9))


def resolve_table(table: dict, robot=None, sample_time: float | None = None) -> dict:
    """A controller table with every field filled by the precedence rule (module docstring).

    ``table`` holds the argument and scenario layers already merged (a value of
    None is "unset"); this adds the variant, robot and built-in layers, sizes
    ``sigma_y`` to the robot and checks the channel names against it. Values
    are not validated here: the configuration class does that (and names the field).

    Parameters
    ----------
    table : dict
        ``type``, ``variant`` and any fields.
    robot : optional
        A robot name, file, description, model or gait (None: no robot layer).
    sample_time : float, optional
        The controller's sample time (s): the built-in observer substeps.

    Returns
    -------
    dict
        A complete table for :meth:`ControllerConfig.model_validate`.

    Raises
    ------
    ValueError
        If ``sigma_y`` has neither 1 nor n entries, or a channel is unknown for the robot.
    """
    given = {k: v for k, v in table.items() if v is not None}
    type_name = given.get("type", DEFAULT_TYPE)
    try:
        cls = config_class(type_name)
    except ValueError:
        return {"variant": "robust", **given, "type": type_name}  # the configuration's validation names the type
    fields = cls.model_fields
    desc = _description(robot)
    variant = given.get("variant", "robust")
    built_in = {k: f.default for k, f in fields.items() if k not in ("type", "variant")}
    if "observer_substeps" in fields:
        built_in["observer_substeps"] = observer_substeps_for(sample_time)
    robot_layer = {"torque_limit": desc.actuators.torque_limit} if desc is not None and "torque_limit" in fields else {}
    variant_layer = {k: v for k, v in VARIANT_VALUES.get(variant, {}).items() if k in fields}
    out = {**built_in, **robot_layer, **variant_layer, **given, "type": type_name, "variant": variant}
    _disturbance_rates_for(out, sample_time)
    if "speed_yield" not in given:
        _variant_yield_for(out)
    if desc is not None:
        _size_sigma_y(out, desc)
        _check_channels(out, desc)
    return out


def _disturbance_rates_for(out: dict, sample_time) -> None:
    """The disturbance observer's rates for the controller's sample time (module docstring), in place."""
    dobs = out.get("disturbance_observer")
    if dobs is None or dobs is False or not isinstance(sample_time, (int, float)) or not sample_time > 0:
        return
    if isinstance(dobs, dict):
        try:
            dobs = DisturbanceObserverConfig.model_validate(dobs)
        except ValidationError:
            return  # the configuration's validation names the field
    if isinstance(dobs, DisturbanceObserverConfig):
        scaled = dobs.scaled_to_sample_time(float(sample_time))
        if scaled is not dobs:
            out["disturbance_observer"] = scaled


def _variant_yield_for(out: dict) -> None:
    """The variant's speed yield on the channels the resolved disturbance observer estimates, in place: switching
    the observer off (or a channel of it) switches the yield to it off too, instead of failing validation."""
    sy, dobs = out.get("speed_yield"), out.get("disturbance_observer")
    if not isinstance(sy, SpeedYieldConfig):
        return
    if isinstance(dobs, dict):
        estimated = tuple((dobs.get("channels") or {}))
    else:
        estimated = tuple(dobs.channels) if isinstance(dobs, DisturbanceObserverConfig) else ()
    keep = {k: v for k, v in sy.scales().items() if k in estimated}
    out["speed_yield"] = SpeedYieldConfig(**keep) if keep else None


def _size_sigma_y(out: dict, desc) -> None:
    sig = out.get("sigma_y")
    if sig is None:
        return
    if isinstance(sig, (int, float)) and not isinstance(sig, bool):
        sig = (sig,)
    if not isinstance(sig, (list, tuple)):
        return  # the field's validation reports it
    if len(sig) == 1:
        out["sigma_y"] = tuple(sig) * desc.n
    elif len(sig) != desc.n:
        raise ValueError(
            f"controller.sigma_y must have 1 or {desc.n} entries (one per generalized coordinate of {desc.name}); "
            f"got {len(sig)}"
        )


def _check_channels(out: dict, desc) -> None:
    dob = out.get("disturbance_observer")
    dob_channels = (
        dob.channels
        if isinstance(dob, DisturbanceObserverConfig)
        else (dob or {}).get("channels", {})
        if isinstance(dob, dict)
        else {}
    )
    names = {"disturbance_observer.channels": dob_channels or {}, "channels": out.get("channels") or {}}
    if not any(names.values()):
        return
    from ..model.channels import channel_names
    from ..model.topology import compile_topology

    known = channel_names(compile_topology(desc))
    for field, chans in names.items():
        bad = [nm for nm in chans if nm not in known and nm not in ("generalized", IMPACT_CHANNEL)]
        if bad:
            raise ValueError(
                f"controller.{field}: unknown channel {bad[0]!r} for robot {desc.name!r}; known: {', '.join(known)}"
            )


def controller_config(
    type: str = DEFAULT_TYPE,
    robot=None,
    variant: str = "robust",
    *,
    scenario: dict | None = None,
    sample_time: float | None = None,
    **overrides,
) -> ControllerConfig:
    """The configuration of a controller type, by the precedence rule (module docstring).

    Parameters
    ----------
    type : str
        A registered controller type.
    robot : str, RobotDescription, model or Gait, optional
        The robot layer (motor limit; sizes ``sigma_y``; checks channel names).
    variant : {"robust", "paper"}
        The variant layer.
    scenario : dict, optional
        A scenario's ``[controller]`` table (its ``type`` and ``variant`` give way to the arguments).
    sample_time : float, optional
        The controller's sample time (s): the built-in observer substeps.
    **overrides
        The argument layer: any field of the family's configuration.

    Returns
    -------
    ControllerConfig
        An instance of the family's class (:func:`config_class`).

    Raises
    ------
    pydantic.ValidationError
        Naming the field that is wrong.
    TypeError
        If ``type`` is not a str (e.g. a gait given first: the gait is the ``robot`` argument).

    Examples
    --------
    >>> cfg = controller_config("hinf_output_feedback", "rabbit", "robust", gamma=3e4)   # doctest: +SKIP
    """
    if not isinstance(type, str):
        raise TypeError(
            "controller_config(type, robot=None, variant='robust', ...) takes the controller type first, a str such "
            f"as 'hinf_output_feedback'; got a {type.__class__.__name__} (for a gait: controller_config(type, gait))"
        )
    table = {**(scenario or {}), **overrides, "type": type, "variant": variant}
    return ControllerConfig.from_table(table, robot, sample_time)
