"""The atlas spec: a validated TOML sweep of designs x disturbance families (and basins).

Example (the shipped ``smoke`` spec is a complete, small one)::

    name = "my_atlas"
    steps = 10                       # a run survives if it completes this many steps
    probe_fractions = [0.25, 0.5, 0.75]
    scan_points = 8                  # coarse scan (one batch) before the bisection
    batch_size = 32                  # at most this many cases per task

    [base]                           # scenario keys shared by every case (optional)
    sample_time = 0.001

    [[designs]]
    name = "hzd"
    controller = { type = "hzd" }

    [[designs]]
    name = "hinf"
    label = "H-inf output feedback"
    controller = { type = "hinf_output_feedback", gamma = 1e4 }

    [families.slope_down]            # a family from hinfwalk.experiments.atlas.FAMILIES
    hi = 10.0                        # search interval and resolution (the family's unit)
    resolution = 0.25
    scan_points = 10                 # 1, 2, ..., 10 deg first (default: the spec's scan_points)

    [families.hip_force]             # {} : the family's defaults

    [[grids]]                        # 2-D design sweep -> heatmap
    name = "gamma_rho2"
    design = "hinf"
    families = ["slope_down"]
    x = { key = "controller.gamma", values = [5e3, 1e4, 1e5] }
    y = { key = "controller.rho.2", values = [3.0, 10.0, 30.0], label = "rho2" }

    [[basins]]                       # 2-D grid of initial conditions -> steps survived
    name = "initial"
    x = { key = "initial.deviation", values = [0.0, 0.1, 0.2] }
    y = { key = "initial.velocity_estimate_error", values = [-0.2, 0.0, 0.2] }

A **design** is a partial scenario: ``name``, an optional ``label``, and any
top-level scenario keys (``controller``, ``sample_time``, ...). Its keys are
validated by building the scenario (:func:`hinfwalk.experiments.schema.scenario_from_dict`),
so keys added to the scenario schema are available at once. ``steps``,
``seed``, ``gait`` and the descriptive keys belong to the spec, not to a design.

**Search.** Survival need not be monotone in the magnitude (in the paper
atlas the robust H-infinity output feedback falls at 18.75, 19 and 20 deg
down-slope but walks 21-23 deg), so a family's search first runs a coarse
scan, ``scan_points``
equally spaced magnitudes from the safe end to the far end (one batch), and
bisects only between the last scanned magnitude survived and the first one
that fails; the result is the first failure, i.e. the largest magnitude
below which every scanned magnitude survives (to the resolution), and the
scanned magnitudes survived beyond it are reported (``survived_beyond``).
See :class:`hinfwalk.experiments.atlas.plan.Search`.

Every error names the field (``families.slope_down.resolution: ...``) and is
raised by :func:`load_spec` / :func:`validate_spec`, before any work starts.
"""

from __future__ import annotations

import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .families import FAMILIES

__all__ = [
    "AtlasSpec",
    "DesignSpec",
    "FamilySettings",
    "GridSpec",
    "BasinSpec",
    "Axis",
    "AtlasSpecError",
    "load_spec",
    "list_specs",
    "spec_from_dict",
]

_NAME = r"^[A-Za-z0-9_\-]+$"
#: Scenario keys a design may not set (the spec sets them for every case).
RESERVED_DESIGN_KEYS = ("steps", "seed", "gait", "title", "description", "paper", "claim")


class AtlasSpecError(ValueError):
    """An atlas spec is invalid; the message names the field(s), on one line."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Axis(_Strict):
    """One axis of a grid or a basin: a scenario key (dotted path; an integer part indexes a list) and its values.

    Attributes
    ----------
    key : str
        The scenario key (``controller.gamma``, ``controller.rho.2``).
    values : list of float, int, bool or str
        Its values (1 to 64).
    label : str
        Axis label; default: the key.
    """

    key: str = Field(min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.([A-Za-z_][A-Za-z0-9_]*|[0-9]+))*$")
    values: list[float | int | bool | str] = Field(min_length=1, max_length=64)
    label: str = ""

    @property
    def title(self) -> str:
        """The axis label: ``label``, else ``key``."""
        return self.label or self.key


class DesignSpec(BaseModel):
    """A design: ``name``, ``label`` and top-level scenario keys (validated by the scenario schema).

    Attributes
    ----------
    name : str
        Identifier (at most 48 characters).
    label : str
        Human-readable description; default: the name.
    """

    model_config = ConfigDict(extra="allow", frozen=True, strict=True)

    name: str = Field(pattern=_NAME, min_length=1, max_length=48)
    label: str = ""

    @property
    def scenario(self) -> dict:
        """The design's partial scenario (every key but ``name`` and ``label``)."""
        return dict(self.model_extra or {})


class FamilySettings(_Strict):
    """Search settings of one family (defaults: the family's own, see ``FAMILIES``).

    Attributes
    ----------
    lo, hi : float or None
        The search interval (the family's unit).
    resolution : float or None
        The bisection stops when the bracket is this narrow.
    scan_points : int or None
        Magnitudes of the coarse scan, in [1, 64]; None: the spec's ``scan_points``.
    designs : list of str or None
        Only these designs; None: every design.
    """

    lo: float | None = Field(None, description="low end of the search interval (the family's unit)")
    hi: float | None = Field(None, description="high end of the search interval")
    resolution: float | None = Field(None, description="bisection stops when the bracket is this narrow")
    scan_points: int | None = Field(
        None,
        ge=1,
        le=64,
        description="magnitudes of the coarse scan before the bisection (default: the spec's scan_points)",
    )
    designs: list[str] | None = Field(None, description="only these designs (default: every design)")


class GridSpec(_Strict):
    """A 2-D sweep of one design's keys; each point is a design searched in ``families`` (a heatmap each).

    Attributes
    ----------
    name : str
        Identifier (at most 32 characters).
    design : str
        The design whose keys are swept.
    families : list of str
        The families searched at each point (at least one).
    x, y : Axis
        The swept keys.
    """

    name: str = Field(pattern=_NAME, min_length=1, max_length=32)
    design: str
    families: list[str] = Field(min_length=1)
    x: Axis
    y: Axis


class BasinSpec(_Strict):
    """A 2-D grid of initial conditions (any two scenario keys) -> steps survived, per design.

    Attributes
    ----------
    name : str
        Identifier (at most 32 characters).
    designs : list of str or None
        The designs run on the grid; None: every design.
    steps : int or None
        Steps of each run, in [1, 200]; None: the spec's.
    x, y : Axis
        The grid's axes.
    """

    name: str = Field(pattern=_NAME, min_length=1, max_length=32)
    designs: list[str] | None = None
    steps: int | None = Field(None, ge=1, le=200)
    x: Axis
    y: Axis


class AtlasSpec(_Strict):
    """A robustness atlas (module docstring).

    Attributes
    ----------
    name : str
        Identifier (letters, digits, ``_``, ``-``; at most 64 characters).
    title, description : str
        Descriptive text for the report.
    steps : int
        N in [1, 200]: a run survives if it completes N steps.
    gait : str
        The gait every case walks (a shipped gait's name or a gait file).
    seed : int
        Seed of the random disturbances, >= 0.
    probe_fractions : list of float
        Poincare deviation and 10-step time at these fractions of the survived range (at most 10).
    probe_tolerance : float
        An evaluated magnitude this close (fraction of the survived range, in [0, 0.5)) stands in for a probe.
    scan_points : int
        Magnitudes of a search's coarse scan, in [1, 64] (1: bisection only).
    batch_size : int
        At most this many cases per task, in [1, 256].
    engine : {"auto", "compiled", "vm"}
        Simulator code (:meth:`hinfwalk.experiments.atlas.plan.Plan.engine`).
    base : dict
        Scenario keys shared by every case.
    designs : list of DesignSpec
        At least one.
    families : dict of str to FamilySettings
        The families searched, with their settings.
    grids : list of GridSpec
        2-D design sweeps.
    basins : list of BasinSpec
        2-D grids of initial conditions.
    """

    name: str = Field(pattern=_NAME, min_length=1, max_length=64)
    title: str = ""
    description: str = ""
    steps: int = Field(10, ge=1, le=200, description="N: a run survives if it completes N steps")
    gait: str = "rabbit"
    seed: int = Field(0, ge=0)
    probe_fractions: list[float] = Field(
        [0.25, 0.5, 0.75],
        max_length=10,
        description="Poincare deviation and 10-step time at these fractions of the survived range",
    )
    probe_tolerance: float = Field(
        0.1,
        ge=0.0,
        lt=0.5,
        description="an evaluated magnitude this close (fraction of the survived range) stands in for a probe",
    )
    scan_points: int = Field(
        8,
        ge=1,
        le=64,
        description="a search first runs this many equally spaced magnitudes (the far end included) "
        "in one batch, then bisects below the first failure; 1: bisection only",
    )
    batch_size: int = Field(
        32,
        ge=1,
        le=256,
        description="at most this many cases per task (a task shares one simulator among its cases)",
    )
    engine: Literal["auto", "compiled", "vm"] = Field(
        "auto",
        description="simulator code: compiled C, CasADi's VM, or auto (the VM where a magnitude would compile new "
        "code)",
    )
    base: dict[str, Any] = Field(default_factory=dict, description="scenario keys shared by every case")
    designs: list[DesignSpec] = Field(min_length=1)
    families: dict[str, FamilySettings] = Field(default_factory=dict)
    grids: list[GridSpec] = Field(default_factory=list)
    basins: list[BasinSpec] = Field(default_factory=list)

    def family_interval(self, family: str) -> tuple[float, float, float]:
        """(lo, hi, resolution) of a family: the spec's settings over the family's defaults.

        Parameters
        ----------
        family : str
            A family of ``FAMILIES``.

        Returns
        -------
        (float, float, float)
        """
        f = FAMILIES[family]
        s = self.families.get(family) or FamilySettings()
        return (
            f.lo if s.lo is None else s.lo,
            f.hi if s.hi is None else s.hi,
            f.resolution if s.resolution is None else s.resolution,
        )

    def family_scan_points(self, family: str) -> int:
        """Magnitudes of a family's coarse scan: the family's setting, else the spec's ``scan_points``.

        Parameters
        ----------
        family : str
            A family's name.

        Returns
        -------
        int
        """
        s = self.families.get(family) or FamilySettings()
        return self.scan_points if s.scan_points is None else s.scan_points


def _format_pydantic(exc: ValidationError, root: dict) -> str:
    parts = []
    for e in exc.errors():
        loc = _loc(e["loc"], root)
        msg = e["msg"]
        if "input" in e and not isinstance(e["input"], dict) and e["type"] != "missing":
            msg += f" (got {e['input']!r})"
        parts.append(f"{loc}: {msg}" if loc else msg)
    return "; ".join(parts)


def _loc(loc: tuple, root: dict) -> str:
    """``designs.1.controller`` -> ``designs[hinf].controller`` (design names are friendlier than indices)."""
    out = []
    node: Any = root
    for p in loc:
        if isinstance(p, int) and out and isinstance(node, list):
            item = node[p] if p < len(node) else None
            name = item.get("name") if isinstance(item, dict) else None
            out[-1] = f"{out[-1]}[{name if isinstance(name, str) else p}]"
            node = item
        else:
            out.append(str(p))
            node = node.get(p) if isinstance(node, dict) else None
    return ".".join(out)


def spec_from_dict(data: dict, source: str = "<dict>") -> AtlasSpec:
    """Validate an atlas spec given as a dictionary (the parsed TOML); see :func:`validate_spec` for the checks.

    Parameters
    ----------
    data : dict
        The spec.
    source : str
        What the error messages call it.

    Returns
    -------
    AtlasSpec

    Raises
    ------
    AtlasSpecError
        If ``data`` is not a dict or a field is invalid (the message names it).
    """
    if not isinstance(data, dict):
        raise AtlasSpecError(f"{source}: an atlas spec is a table, got {type(data).__name__}")
    try:
        spec = AtlasSpec.model_validate(data)
    except ValidationError as exc:
        raise AtlasSpecError(f"invalid atlas spec {source}: {_format_pydantic(exc, data)}") from None
    problems = _check(spec)
    if problems:
        raise AtlasSpecError(f"invalid atlas spec {source}: " + "; ".join(problems))
    return spec


def _check(spec: AtlasSpec) -> list[str]:
    """Checks across fields (the scenario-level checks are in :func:`hinfwalk.experiments.atlas.plan.make_plan`)."""
    p: list[str] = []
    names = [d.name for d in spec.designs]
    seen = set()
    for n in names:
        if n in seen:
            p.append(f"designs[{n}].name: duplicate design name {n!r}")
        seen.add(n)
    for d in spec.designs:
        for k in RESERVED_DESIGN_KEYS:
            if k in d.scenario:
                p.append(f"designs[{d.name}].{k}: set by the atlas spec for every case, not per design")
    for k in RESERVED_DESIGN_KEYS + ("name",):
        if k in spec.base:
            p.append(f"base.{k}: set by the atlas spec itself, not in [base]")
    for i, f in enumerate(spec.probe_fractions):
        if not 0.0 < f < 1.0:
            p.append(f"probe_fractions[{i}]: must be in (0, 1); got {f}")
    known = ", ".join(FAMILIES)
    for fname, s in spec.families.items():
        if fname not in FAMILIES:
            p.append(f"families.{fname}: unknown family; known: {known}")
            continue
        fam = FAMILIES[fname]
        for key in ("lo", "hi"):
            v = getattr(s, key)
            if v is not None and v < 0:
                p.append(f"families.{fname}.{key}: magnitudes are >= 0 (the direction is part of the family); got {v}")
            elif v is not None and not fam.domain[0] <= v <= fam.domain[1]:
                p.append(
                    f"families.{fname}.{key}: must be in [{fam.domain[0]:g}, {fam.domain[1]:g}] {fam.unit}; got {v}"
                )
        if s.resolution is not None and s.resolution <= 0:
            p.append(f"families.{fname}.resolution: must be > 0; got {s.resolution}")
        lo, hi, res = spec.family_interval(fname)
        if lo >= 0 and hi >= 0 and res > 0:
            if lo >= hi:
                p.append(f"families.{fname}: lo ({lo:g}) must be below hi ({hi:g})")
            elif res >= hi - lo:
                p.append(f"families.{fname}.resolution: must be below hi - lo = {hi - lo:g}; got {res:g}")
        for dn in s.designs or []:
            if dn not in names:
                p.append(f"families.{fname}.designs: unknown design {dn!r}; designs: {', '.join(names)}")
    grid_names = set()
    for g in spec.grids:
        if g.name in grid_names:
            p.append(f"grids[{g.name}].name: duplicate grid name")
        grid_names.add(g.name)
        if g.design not in names:
            p.append(f"grids[{g.name}].design: unknown design {g.design!r}; designs: {', '.join(names)}")
        for fname in g.families:
            if fname not in FAMILIES:
                p.append(f"grids[{g.name}].families: unknown family {fname!r}; known: {known}")
        if g.x.key == g.y.key:
            p.append(f"grids[{g.name}]: x and y vary the same key {g.x.key!r}")
    basin_names = set()
    for b in spec.basins:
        if b.name in basin_names:
            p.append(f"basins[{b.name}].name: duplicate basin name")
        basin_names.add(b.name)
        for dn in b.designs or []:
            if dn not in names:
                p.append(f"basins[{b.name}].designs: unknown design {dn!r}; designs: {', '.join(names)}")
        if b.designs is not None and not b.designs:
            p.append(f"basins[{b.name}].designs: empty (omit it for every design)")
        if b.x.key == b.y.key:
            p.append(f"basins[{b.name}]: x and y vary the same key {b.x.key!r}")
    if not spec.families and not spec.grids and not spec.basins:
        p.append("families: nothing to do (no families, grids or basins)")
    return p


def load_spec(path_or_name: str | Path) -> AtlasSpec:
    """Read an atlas spec: a path to a TOML file, or the name of a shipped one (``paper``, ``design_space``, ``smoke``).

    Parameters
    ----------
    path_or_name : str or Path
        A ``.toml`` file (or any existing path), or a shipped spec's name.

    Returns
    -------
    AtlasSpec

    Raises
    ------
    AtlasSpecError
        The file does not exist or is not valid TOML, or a field is invalid
        (the message names it).
    """
    p = Path(path_or_name)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise AtlasSpecError(f"atlas spec file {p} does not exist")
        from ..._io import read_toml_text

        try:
            text, source = read_toml_text(p), str(p)
        except UnicodeDecodeError:
            raise AtlasSpecError(f"{p} is not a text (UTF-8) TOML file") from None
        except IsADirectoryError:
            raise AtlasSpecError(f"{p} is a folder, not an atlas spec file") from None
    else:
        shipped = _shipped()
        if str(path_or_name) not in shipped:
            raise AtlasSpecError(
                f"no atlas spec named {str(path_or_name)!r}; shipped: {', '.join(sorted(shipped))} (or give a .toml "
                "file)"
            )
        text, source = shipped[str(path_or_name)], f"{path_or_name} (shipped)"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise AtlasSpecError(f"{source} is not valid TOML: {exc}") from None
    if p.suffix == ".toml" or p.exists():
        data = _resolve_files(data, p.parent)
    return spec_from_dict(data, source)


def _resolve_files(data: dict, folder: Path) -> dict:
    """The files a spec names (its gait; a robot or gait in [base] or a design) relative to the spec's folder."""
    from ..._io import resolve_beside

    data = dict(data)
    if "gait" in data:
        data["gait"] = resolve_beside(data["gait"], folder)
    if isinstance(data.get("base"), dict):
        data["base"] = {k: resolve_beside(v, folder) if k in ("robot", "gait") else v for k, v in data["base"].items()}
    if isinstance(data.get("designs"), list):
        data["designs"] = [
            {k: resolve_beside(v, folder) if k in ("robot", "gait") else v for k, v in d.items()}
            if isinstance(d, dict)
            else d
            for d in data["designs"]
        ]
    return data


def _shipped() -> dict[str, str]:
    folder = resources.files("hinfwalk.experiments.atlas") / "specs"
    return {f.name[: -len(".toml")]: f.read_text() for f in folder.iterdir() if f.name.endswith(".toml")}


def list_specs() -> list[str]:
    """Names of the shipped atlas specs."""
    return sorted(_shipped())


def slug(text: str) -> str:
    """A file-name-safe version of ``text``."""
    return re.sub(r"[^A-Za-z0-9_.\-]+", "_", text).strip("_") or "x"
