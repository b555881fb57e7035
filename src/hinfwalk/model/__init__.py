"""Stage 1 of the pipeline: the biped's hybrid model.

Public surface: :func:`load` (a shipped robot by name, or a ``.toml``/``.urdf``
description file), :func:`list_robots`, :class:`PlanarBiped`,
:class:`RobotDescription` (and :class:`DescriptionError`), :class:`Topology`
(:func:`compile_topology`: what a description compiles to), :func:`rabbit`,
:class:`BipedParameters`, :func:`rabbit_parameters`, :class:`ImpactResult`,
:class:`HybridBipedModel` (the interface every stage reads sizes and
conventions from), and RABBIT's constants ``RELABEL``, ``INPUT_MATRIX``,
``POINT_NAMES``.
"""

from .biped import CasadiBiped, ImpactResult, PlanarBiped, load, rabbit
from .description import DescriptionError, RobotDescription, description_from_parameters, list_robots, load_description
from .interface import HybridBipedModel
from .parameters import INPUT_MATRIX, POINT_NAMES, RELABEL, BipedParameters, rabbit_parameters
from .topology import Topology, compile_topology
from .urdf import from_urdf  # registers the .urdf reader of load_description

__all__ = [
    "load",
    "list_robots",
    "PlanarBiped",
    "HybridBipedModel",
    "RobotDescription",
    "DescriptionError",
    "load_description",
    "from_urdf",
    "Topology",
    "compile_topology",
    "description_from_parameters",
    "rabbit",
    "BipedParameters",
    "rabbit_parameters",
    "ImpactResult",
    "CasadiBiped",
    "RELABEL",
    "INPUT_MATRIX",
    "POINT_NAMES",
]
