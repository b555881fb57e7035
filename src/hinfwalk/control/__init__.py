"""Stage 5 of the pipeline: controllers.

Public surface: the sampled-data :class:`Controller` interface and the
model-free :class:`ZeroTorque`, :class:`ConstantTorque`, :class:`JointPD`;
:class:`HZDController`; :class:`HinfStateFeedback` with
:func:`design_state_feedback` (:class:`StateFeedbackDesign`); the observer-based
:class:`HinfOutputFeedback` and :class:`PDLuenberger` with
:func:`design_output_feedback` (:class:`OutputFeedbackDesign`) and
:func:`pd_luenberger_gains`, composed from :class:`ObserverBasedController`,
:class:`TableSchedule` / :class:`ConstantSchedule`; :class:`ContactLimits`
(the contact-aware torque); one configuration per family
(:class:`ControllerConfig`, :class:`HZDConfig`, :class:`StateFeedbackConfig`,
:class:`OutputFeedbackConfig`, :func:`controller_config`: the precedence rule);
the one synthesis cache :class:`Syntheses`; and the registry of controllers by
name (:data:`CONTROLLERS`, :func:`register_controller`, :func:`build_controller`,
:func:`controller`).
"""

from .base import ConstantTorque, Controller, JointPD, ZeroTorque
from .config import (
    ControllerConfig,
    DisturbanceObserverConfig,
    HZDConfig,
    OutputFeedbackConfig,
    StateFeedbackConfig,
    controller_config,
)
from .contact import ContactLimits
from .hzd import HZDController
from .observer import ConstantSchedule, ObserverBasedController, TableSchedule
from .output_feedback import (
    HinfLaw,
    HinfOutputFeedback,
    OutputFeedbackDesign,
    PDLaw,
    PDLuenberger,
    design_output_feedback,
    pd_luenberger_gains,
)
from .reference import FullStateController
from .registry import CONTROLLERS, build_controller, controller, register_controller
from .state_feedback import HinfStateFeedback, StateFeedbackDesign, design_state_feedback
from .synthesis import Syntheses

__all__ = [
    "Controller",
    "ZeroTorque",
    "ConstantTorque",
    "JointPD",
    "HZDController",
    "HinfStateFeedback",
    "StateFeedbackDesign",
    "design_state_feedback",
    "HinfOutputFeedback",
    "PDLuenberger",
    "HinfLaw",
    "PDLaw",
    "FullStateController",
    "OutputFeedbackDesign",
    "design_output_feedback",
    "pd_luenberger_gains",
    "ObserverBasedController",
    "TableSchedule",
    "ConstantSchedule",
    "ContactLimits",
    "ControllerConfig",
    "HZDConfig",
    "StateFeedbackConfig",
    "OutputFeedbackConfig",
    "DisturbanceObserverConfig",
    "controller_config",
    "Syntheses",
    "CONTROLLERS",
    "register_controller",
    "build_controller",
    "controller",
]
