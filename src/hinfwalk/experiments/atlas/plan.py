"""From a validated spec to cases: designs (with grid points), searches (a coarse scan, then bisection), basin points.

A **case** is one simulation: a design, a family and a magnitude (or a basin
grid point, or the design's undisturbed baseline), turned into a complete
scenario dictionary. Its **digest** is a hash of that validated scenario and
of the code version of hinfwalk's simulation stack
(:func:`hinfwalk.experiments.atlas.worker.code_version`): two cases with the
same scenario are one run (e.g. magnitude 0 of every family of a design is
its baseline), and a finished case is never run again in the same output
folder (resume), unless the simulator, the controllers or the model change.

Search (:class:`Search`): scan, then bisect
-------------------------------------------
Survival need not be monotone in the magnitude (in the paper atlas the
robust H-infinity output feedback falls at 18.75, 19 and 20 deg down-slope
but walks 21-23 deg): a plain bisection between the ends of the interval
could land on either side of such an island. For a (design, family) pair with interval [lo, hi],
resolution r, ``scan_points`` G and direction "max" (largest magnitude
survived; "min" mirrors it, scanning down from hi):

1. the safe end lo is run; if it is not survived the search ends (no
   magnitude is survived; its fall reason is reported);
2. the coarse scan: lo + k (hi - lo) / G for k = 1..G (the far end hi is
   the last), all at once (one batch of a worker);
3. the first failure of the scan, the smallest scanned magnitude that falls,
   and the scanned magnitude before it (survived, like every one below it)
   bracket [good, bad]; if every scanned magnitude survives, the search ends
   "capped" (the largest magnitude survived is at least hi);
4. [good, bad] is halved until bad - good <= r; the result is good (survived,
   and so is every scanned magnitude below it) with the fall reason of bad,
   "just beyond it": the **first failure**. Scanned magnitudes beyond the
   first failure that are survived again are reported (``survived_beyond``,
   and a note): the response is not monotone there;
5. then the probes: the Poincare deviation and 10-step time at
   safe + f (good - safe) for each f of ``probe_fractions``; an evaluated,
   survived magnitude within ``probe_tolerance`` (good - safe) of that
   target stands in for it (no new run).

Islands of failure narrower than the scan step, below the first failure
found, can be missed; G = 1 is the plain bisection of earlier versions.
Survived means ``status == "completed"``: N steps (the spec's ``steps``)
completed with no fall. Every evaluated magnitude is in the Parquet rows.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

from ..._io import reraise_interrupt
from ..schema import ScenarioError, scenario_from_dict
from .families import FAMILIES, Family, clean_magnitude, merge
from .spec import AtlasSpec, AtlasSpecError, Axis

_clean = clean_magnitude

__all__ = ["Design", "Case", "Search", "Plan", "make_plan", "merge", "set_path"]

#: Bumped when the meaning of a stored row changes.
STORE_FORMAT = 1
#: ``engine = "auto"`` compiles a design's simulator code only if at least this many cases can share it
#: (a compilation costs 1-7 s, about as much as 10-20 runs of 10 steps in CasADi's VM).
MIN_CASES_TO_COMPILE = 20


def _get(d: Any, parts: list[str]):
    for p in parts:
        if isinstance(d, dict) and p in d:
            d = d[p]
        elif isinstance(d, (list, tuple)) and p.isdigit() and int(p) < len(d):
            d = d[int(p)]
        else:
            raise KeyError(".".join(parts))
    return d


def set_path(partial: dict, path: str, value, full: dict) -> dict:
    """A copy of ``partial`` with ``path`` (``a.b`` or ``a.b.2`` for a list entry) set to ``value``.

    ``full`` is the complete scenario of ``partial`` (its model dump): a list
    entry is set in the list the scenario would otherwise use.

    Parameters
    ----------
    partial : dict
        A partial scenario (not modified).
    path : str
        Dotted key; only the last part may be a list index.
    value : Any
        The value to set.
    full : dict
        The complete scenario of ``partial``.

    Returns
    -------
    dict

    Raises
    ------
    KeyError
        If an index is not last, the key above it is not a list of the scenario, or the index is out of range.
    """
    out = copy.deepcopy(partial)
    parts = path.split(".")
    node = out
    for i, p in enumerate(parts[:-1]):
        if parts[i + 1].isdigit():  # the next part indexes a list held under p
            idx = int(parts[i + 1])
            if i + 2 != len(parts):
                raise KeyError(f"{path}: only the last part may index a list")
            try:
                current = list(node[p]) if p in node else list(_get(full, parts[: i + 1]))
            except (KeyError, TypeError):
                raise KeyError(f"{path}: {'.'.join(parts[: i + 1])} is not a list of the scenario") from None
            if not isinstance(current, list) or idx >= len(current):
                raise KeyError(f"{path}: index {idx} out of range (length {len(current)})")
            current[idx] = value
            node[p] = current
            return out
        nxt = node.get(p)
        if not isinstance(nxt, dict):
            nxt = {}
            node[p] = nxt
        node = nxt
    node[parts[-1]] = value
    return out


def effective(dump: dict) -> dict:
    """A scenario dump with the controller's table filled by the precedence rule
    (:func:`hinfwalk.control.config.resolve_table`).
    """
    from ...control.config import ControllerConfig, resolve_table

    c = dump.get("controller")
    if not isinstance(c, dict):
        return dump
    try:
        resolved = ControllerConfig.model_validate(
            resolve_table(c, dump.get("robot", "rabbit"), dump.get("sample_time"))
        ).to_table()
    except Exception as exc:
        reraise_interrupt(exc)  # a Ctrl-C inside a C call is not a failure
        return dump
    return {**dump, "controller": resolved}


def _one_line(exc: Exception) -> str:
    text = str(exc)
    if isinstance(exc, ScenarioError) and ":\n" in text:
        text = text.split(":\n", 1)[1]
    return "; ".join(s.strip() for s in text.splitlines() if s.strip())


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


@dataclass(frozen=True)
class Design:
    """A design of the atlas: a partial scenario (``base`` merged in), maybe a grid point.

    Attributes
    ----------
    name : str
        The design's name (a grid point's says its axis values).
    label : str
        Human-readable description.
    scenario : dict
        The partial scenario.
    grid : str or None
        The grid this design is a point of (None for a design of the spec).
    grid_x, grid_y : Any
        The grid point's axis values.
    """

    name: str
    label: str
    scenario: dict
    grid: str | None = None
    grid_x: Any = None
    grid_y: Any = None


@dataclass(frozen=True)
class Case:
    """One simulation (module docstring).

    Attributes
    ----------
    kind : {"baseline", "search", "probe", "basin"}
        What the run is for.
    design : str
        The design's name.
    family : str
        The family's name; the basin's name for a basin point; "" for the baseline.
    magnitude : float or None
        The family's magnitude (None for the baseline and basin points).
    x, y : Any
        A basin point's axis values (None otherwise).
    scenario : dict
        The validated scenario (its JSON-able model dump).
    digest : str
        Hash of the scenario and the code version: cases with one digest are one run.
    """

    kind: str  # "baseline", "search", "probe" or "basin"
    design: str
    family: str  # family name; basin name for basins; "" for the baseline
    magnitude: float | None
    x: Any
    y: Any
    scenario: dict  # validated scenario (JSON-able model dump)
    digest: str

    @property
    def row_key(self) -> str:
        """Identity of the row (one per requested case; several rows may share a digest)."""
        key = json.dumps(
            [self.kind, self.design, self.family, self.magnitude, self.x, self.y, self.digest], default=str
        )
        return hashlib.sha256(key.encode()).hexdigest()[:20]


class Search:
    """Scan, then bisection, of one (design, family) pair (module docstring); a state machine fed with outcomes.

    Parameters
    ----------
    design : Design
    family : Family
    lo, hi, resolution : float
        Interval and resolution (the family's unit).
    probe_fractions : sequence of float
        In (0, 1).
    skip : str, optional
        The family does not apply to the design: the search is done at once with this note.
    probe_tolerance : float
        Fraction of the survived range within which an evaluated magnitude stands in for a probe.
    note : str
        A note on the interval (reported).
    scan_points : int
        G >= 1: the coarse scan's magnitudes, safe + k (far - safe) / G for k = 1..G
        (the far end last). 1: no scan (the far end, then bisection).
    """

    def __init__(
        self,
        design: Design,
        family: Family,
        lo: float,
        hi: float,
        resolution: float,
        probe_fractions,
        skip: str | None = None,
        probe_tolerance: float = 0.0,
        note: str = "",
        scan_points: int = 1,
    ):
        if int(scan_points) != scan_points or scan_points < 1:
            raise ValueError(f"scan_points must be an integer >= 1; got {scan_points!r}")
        self.design = design
        self.family = family
        self.lo, self.hi, self.resolution = float(lo), float(hi), float(resolution)
        self.probe_fractions = tuple(probe_fractions)
        self.probe_tolerance = float(probe_tolerance)
        self.scan_points = int(scan_points)
        self.probes: list[float] = []
        self.sign = 1.0 if family.direction == "max" else -1.0
        self.safe, self.far = (self.lo, self.hi) if family.direction == "max" else (self.hi, self.lo)
        step = (self.far - self.safe) / self.scan_points
        self.scan = [_clean(self.safe + k * step) for k in range(1, self.scan_points)] + [_clean(self.far)]
        self.scan_step = abs(step)
        self.beyond: list[float] = []
        self.outcomes: dict[float, dict] = {}
        self.requested: set[float] = set()
        self.notes: list[str] = [n for n in (skip, note) if n]
        self.skipped = skip is not None
        self.phase = "done" if skip else "safe"
        self.good: float | None = None
        self.bad: float | None = None
        self.capped = False

    @property
    def key(self) -> tuple[str, str]:
        """(design name, family name)."""
        return (self.design.name, self.family.name)

    @property
    def done(self) -> bool:
        """True once the search requests nothing more (after the probes, or at once if skipped)."""
        return self.phase == "done"

    @property
    def note(self) -> str:
        """The search's notes (skip reason, interval limits, what it found), joined by ``"; "``."""
        return "; ".join(self.notes)

    def max_evaluations(self) -> int:
        """Upper bound of the distinct magnitudes this search runs (for progress bars)."""
        if self.skipped:
            return 0
        bisect = max(0, math.ceil(math.log2(self.scan_step / self.resolution) - 1e-9))
        return 1 + len(self.scan) + bisect + len(self.probe_fractions)

    def _want(self, *ms: float) -> list[float]:
        new = []
        for m in ms:
            m = _clean(m)
            if m not in self.requested:
                self.requested.add(m)
                new.append(m)
        return new

    def _pending(self, *ms) -> bool:
        return any(_clean(m) not in self.outcomes for m in ms)

    def requests(self) -> list[tuple[str, float]]:
        """(kind, magnitude) to run next (each returned once); empty while waiting or when done.

        The scan's magnitudes (and the probes) come all at once: the driver
        sends them to a worker together.
        """
        if self.phase == "safe":
            return [("search", m) for m in self._want(self.safe)]
        if self.phase == "scan":
            return [("search", m) for m in self._want(*self.scan)]
        if self.phase == "bisect":
            return [("search", m) for m in self._want(0.5 * (self.good + self.bad))]
        if self.phase == "probe":
            return [("probe", m) for m in self._want(*self.probes)]
        return []

    def _choose_probes(self) -> list[float]:
        """safe + f (good - safe) for each fraction f, or an evaluated survived magnitude within the tolerance of it."""
        if self.good is None or self.good == _clean(self.safe):
            return []
        span = abs(self.good - self.safe)
        lo, hi = sorted((self.safe, self.good))
        survived = [m for m, o in self.outcomes.items() if o.get("survived") and lo <= m <= hi]
        out = []
        for f in self.probe_fractions:
            target = _clean(self.safe + f * (self.good - self.safe))
            near = [m for m in survived if abs(m - target) <= self.probe_tolerance * span]
            m = min(near, key=lambda v: abs(v - target)) if near else target
            if m not in out:
                out.append(m)
        return out

    def feed(self, magnitude: float, outcome: dict) -> None:
        """Record the outcome of a magnitude this search requested, and advance.

        Parameters
        ----------
        magnitude : float
            A magnitude the search requested.
        outcome : dict
            Its run's outcome (``survived`` and the metrics).
        """
        m = _clean(magnitude)
        self.outcomes[m] = outcome
        ok = bool(outcome.get("survived"))
        if self.phase == "safe" and m == _clean(self.safe):
            if not ok:
                self.notes.append("the safe end is not survived")
                self.bad = m
                self.phase = "done"
            else:
                self.good = m
                self.phase = "scan"
        elif self.phase == "scan" and m in self.scan and not self._pending(*self.scan):
            self._scanned()
        elif self.phase == "bisect" and m == _clean(0.5 * (self.good + self.bad)):
            if ok:
                self.good = m
            else:
                self.bad = m
            self._next_bisect()
        if self.phase == "probe" and not self._pending(*self.probes):
            self.phase = "done"

    def _scanned(self) -> None:
        """Every scanned magnitude is in: bracket the first failure, or end capped."""
        first = next((k for k, m in enumerate(self.scan) if not self.outcomes[m].get("survived")), None)
        u = f" {self.family.unit}" if self.family.unit else ""
        if first is None:
            self.good, self.capped = self.scan[-1], True
            self.notes.append(f"survives the far end of the interval ({_fmt(self.far)}{u}); the limit is beyond it")
            self._to_probes()
            return
        self.good = self.scan[first - 1] if first > 0 else _clean(self.safe)
        self.bad = self.scan[first]
        self.beyond = [m for m in self.scan[first + 1 :] if self.outcomes[m].get("survived")]
        if self.beyond:
            self.notes.append(
                f"not monotone: survives again at {', '.join(_fmt(m) for m in self.beyond)}{u}, "
                "beyond the first failure "
                f"(the result is the largest magnitude below which every scanned magnitude survives)"
            )
        self._next_bisect()

    def _next_bisect(self) -> None:
        if abs(self.bad - self.good) <= self.resolution * (1 + 1e-9):
            self._to_probes()
        else:
            self.phase = "bisect"

    def _to_probes(self) -> None:
        self.probes = self._choose_probes()
        self.phase = "probe" if self._pending(*self.probes) else "done"

    def result(self) -> dict:
        """The max_magnitude row of this pair (plain Python types)."""
        f, d = self.family, self.design
        o_bad = self.outcomes.get(self.bad) if self.bad is not None else None
        o_good = self.outcomes.get(self.good) if self.good is not None else None
        probes = sorted(m for m in self.probes if m in self.outcomes)
        limit = None if self.good is None else self.good
        claim = f.claim
        claim_met = None
        if claim is not None and self.outcomes:
            if limit is None:
                claim_met = False
            else:
                met = bool(limit >= claim - 1e-12) if f.direction == "max" else bool(limit <= claim + 1e-12)
                claim_met = True if met else (None if self.capped else False)  # capped below the claim: unknown
        return {
            "design": d.name,
            "design_label": d.label,
            "family": f.name,
            "family_label": f.label,
            "unit": f.unit,
            "direction": f.direction,
            "lo": self.lo,
            "hi": self.hi,
            "resolution": self.resolution,
            "baseline_survived": None
            if not self.outcomes
            else bool(self.outcomes.get(_clean(self.safe), {}).get("survived")),
            "max_magnitude": limit,
            "capped": self.capped,
            "first_failure": self.bad if (self.bad is not None and self.good is not None) else None,
            "scan_points": self.scan_points,
            "scan_step": self.scan_step,
            "survived_beyond": list(self.beyond),
            "fall_reason": (o_bad or {}).get("fall_reason") if o_bad else None,
            "fall_steps": (o_bad or {}).get("steps") if o_bad else None,
            "evaluations": len(self.outcomes),
            "max_poincare_deviation_at_max": (o_good or {}).get("max_poincare_deviation"),
            "time_10_steps_at_max": (o_good or {}).get("time_10_steps"),
            "probe_magnitudes": probes,
            "probe_survived": [bool(self.outcomes[m].get("survived")) for m in probes],
            "probe_max_poincare_deviation": [self.outcomes[m].get("max_poincare_deviation") for m in probes],
            "probe_time_10_steps": [self.outcomes[m].get("time_10_steps") for m in probes],
            "paper_claim": claim,
            "claim_met": claim_met,
            "grid": d.grid,
            "grid_x": None if d.grid_x is None else str(d.grid_x),
            "grid_y": None if d.grid_y is None else str(d.grid_y),
            "note": self.note,
        }


@dataclass
class Plan:
    """Everything a sweep runs, built and validated from a spec.

    Attributes
    ----------
    spec : AtlasSpec
        The validated spec.
    code_version : str
        :func:`hinfwalk.experiments.atlas.worker.code_version`, part of every case's digest.
    designs : dict of str to Design
        The spec's designs and the grid points.
    baselines : dict of str to Case
        Each design's undisturbed run.
    searches : list of Search
        One per (design, family) pair.
    basins : list of Case
        The basin points.
    vm_designs : set of str
        Designs whose runs use CasADi's VM under ``engine = "auto"`` (:meth:`engine`).
    """

    spec: AtlasSpec
    code_version: str
    designs: dict[str, Design]
    baselines: dict[str, Case]
    searches: list[Search]
    basins: list[Case]
    vm_designs: set = field(default_factory=set)
    _case_cache: dict = field(default_factory=dict, repr=False)

    def scenario_dict(self, design: Design, overrides: dict, steps: int | None = None) -> dict:
        """The scenario of ``design`` with ``overrides`` and the spec's steps, seed and gait (not validated).

        Parameters
        ----------
        design : Design
            The design.
        overrides : dict
            A partial scenario merged over the design's.
        steps : int, optional
            Steps of the run; default: the spec's.

        Returns
        -------
        dict
        """
        s = self.spec
        return merge(
            design.scenario, overrides, {"name": "atlas", "steps": steps or s.steps, "seed": s.seed, "gait": s.gait}
        )

    def case(
        self, kind: str, design: Design, family: str, magnitude, overrides: dict, x=None, y=None, steps=None
    ) -> Case:
        """Build and validate a case (raises ScenarioError on an invalid scenario).

        Parameters
        ----------
        kind : {"baseline", "search", "probe", "basin"}
            What the run is for.
        design : Design
            The design.
        family : str
            The family's (or basin's) name; "" for the baseline.
        magnitude : float or None
            The family's magnitude.
        overrides : dict
            The partial scenario of the magnitude or basin point (:meth:`scenario_dict`).
        x, y : Any, optional
            A basin point's axis values.
        steps : int, optional
            Steps of the run; default: the spec's.

        Returns
        -------
        Case

        Raises
        ------
        ScenarioError
            If the scenario is not valid.
        """
        sc = scenario_from_dict(self.scenario_dict(design, overrides, steps), source=f"{design.name}")
        digest = hashlib.sha256(f"{STORE_FORMAT}|{self.code_version}|{sc.digest()}".encode()).hexdigest()[:20]
        return Case(kind, design.name, family, magnitude, x, y, sc.model_dump(mode="json"), digest)

    def search_case(self, search: Search, kind: str, magnitude: float) -> Case:
        """The case of ``magnitude`` of a search (built once, then cached).

        Parameters
        ----------
        search : Search
            The (design, family) search.
        kind : {"search", "probe"}
            What the run is for.
        magnitude : float
            The family's magnitude.

        Returns
        -------
        Case
        """
        key = (search.key, kind, magnitude)
        if key not in self._case_cache:
            full = self.baselines[search.design.name].scenario if search.design.name in self.baselines else {}
            self._case_cache[key] = self.case(
                kind, search.design, search.family.name, magnitude, search.family.scenario_overrides(magnitude, full)
            )
        return self._case_cache[key]

    def engine(self, case: Case) -> str:
        """``"c"`` (compiled simulator code, cached on disk) or ``"vm"`` (CasADi's virtual machine, same numbers).

        ``engine = "auto"``: the VM for the cases of a family whose magnitude
        is compiled into the C code today (each new magnitude would compile
        new code, 1-20 s, for a run of 0.1-0.5 s), compiled code otherwise
        (the design's code, compiled once and cached).

        Parameters
        ----------
        case : Case
            The case to run.

        Returns
        -------
        {"c", "vm"}
        """
        mode = self.spec.engine
        if mode == "compiled":
            return "c"
        if mode == "vm" or case.design in self.vm_designs:
            return "vm"
        fam = FAMILIES.get(case.family) if case.kind in ("search", "probe") else None
        return "vm" if fam is not None and fam.compiled else "c"

    def _choose_vm_designs(self) -> None:
        """``engine = "auto"``: a design with fewer than :data:`MIN_CASES_TO_COMPILE` cases that could share its
        compiled code (a grid point with one run-time family, say) runs in the VM: compiling its code would cost as much
        as its runs.
        """
        shared: dict[str, int] = {name: 1 for name in self.designs}
        for s in self.searches:
            if not s.family.compiled:
                shared[s.design.name] += s.max_evaluations()
        for c in self.basins:
            shared[c.design] += 1
        self.vm_designs = {name for name, n in shared.items() if n < MIN_CASES_TO_COMPILE}

    def n_cases_upper(self) -> int:
        """Upper bound of the rows of the sweep (progress bar)."""
        return len(self.baselines) + sum(s.max_evaluations() for s in self.searches) + len(self.basins)


def make_plan(spec: AtlasSpec, code_version: str) -> Plan:
    """Expand a spec into designs, searches and basin cases, and validate every scenario they make.

    Every design is built as a scenario; every (design, family) pair at both
    ends of its interval; every basin point. The first invalid one raises
    :class:`AtlasSpecError` naming the spec field and the scenario field.

    Parameters
    ----------
    spec : AtlasSpec
        The validated spec.
    code_version : str
        :func:`hinfwalk.experiments.atlas.worker.code_version` (part of the digests).

    Returns
    -------
    Plan

    Raises
    ------
    AtlasSpecError
        On the first invalid scenario.
    """
    designs: dict[str, Design] = {}
    plan = Plan(spec, code_version, designs, {}, [], [])
    for d in spec.designs:
        des = Design(d.name, d.label or d.name, merge(spec.base, d.scenario))
        try:
            plan.baselines[d.name] = plan.case("baseline", des, "", None, {})
        except ScenarioError as exc:
            src = "base / designs" if spec.base else "designs"
            raise AtlasSpecError(f"invalid atlas spec: {src}[{d.name}]: {_one_line(exc)}") from None
        designs[d.name] = des
    main = list(designs.values())

    # grid points are designs too
    grid_pairs: list[tuple[Design, str]] = []
    for g in spec.grids:
        base = designs[g.design]
        full = effective(plan.baselines[g.design].scenario)
        for xv in g.x.values:
            for yv in g.y.values:
                try:
                    part = set_path(base.scenario, g.x.key, xv, full)
                    part = set_path(part, g.y.key, yv, merge(full, part))
                except KeyError as exc:
                    raise AtlasSpecError(f"invalid atlas spec: grids[{g.name}]: {exc.args[0]}") from None
                name = f"{g.name}[{_axis_name(g.x)}={_fmt(xv)},{_axis_name(g.y)}={_fmt(yv)}]"
                des = Design(
                    name,
                    f"{base.label}, {_axis_name(g.x)} = {_fmt(xv)}, {_axis_name(g.y)} = {_fmt(yv)}",
                    part,
                    g.name,
                    xv,
                    yv,
                )
                try:
                    plan.baselines[name] = plan.case("baseline", des, "", None, {})
                except ScenarioError as exc:
                    raise AtlasSpecError(
                        f"invalid atlas spec: grids[{g.name}] ({g.x.key} = {xv!r}, "
                        f"{g.y.key} = {yv!r}): {_one_line(exc)}"
                    ) from None
                designs[name] = des
                grid_pairs.extend((des, f) for f in g.families)

    pairs: list[tuple[Design, str]] = []
    for fname, s in spec.families.items():
        chosen = [designs[n] for n in s.designs] if s.designs else main
        pairs.extend((d, fname) for d in chosen)
    pairs.extend(grid_pairs)
    seen = set()
    for des, fname in pairs:
        if (des.name, fname) in seen:
            continue
        seen.add((des.name, fname))
        fam = FAMILIES[fname]
        lo, hi, res = spec.family_interval(fname)
        full = plan.baselines[des.name].scenario
        skip = fam.applies(full)
        note = ""
        if skip is None and fam.limits is not None:
            lo_min, hi_max, note = fam.limits(full)
            if lo_min is not None and lo <= lo_min:
                lo = _clean(lo_min + res)
            if hi_max is not None and hi >= hi_max:
                hi = _clean(hi_max - res)
            if lo >= hi:
                skip = f"the design admits no magnitude of the interval ({note})"
        search = Search(
            des,
            fam,
            lo,
            hi,
            res,
            spec.probe_fractions,
            skip=skip,
            probe_tolerance=spec.probe_tolerance,
            note=note,
            scan_points=spec.family_scan_points(fname),
        )
        if skip is None:
            for end, val in (("lo", lo), ("hi", hi)):
                try:
                    plan.search_case(search, "search", _clean(val))
                except ScenarioError as exc:
                    raise AtlasSpecError(
                        f"invalid atlas spec: families.{fname}.{end} = {val:g} "
                        f"{fam.unit} with designs[{des.name}]: {_one_line(exc)}"
                    ) from None
        plan.searches.append(search)

    for b in spec.basins:
        chosen = [designs[n] for n in b.designs] if b.designs else main
        for des in chosen:
            full = effective(plan.baselines[des.name].scenario)
            for xv in b.x.values:
                for yv in b.y.values:
                    try:
                        part = set_path({}, b.x.key, xv, full)
                        part = set_path(part, b.y.key, yv, merge(full, part))
                        plan.basins.append(plan.case("basin", des, b.name, None, part, x=xv, y=yv, steps=b.steps))
                    except KeyError as exc:
                        raise AtlasSpecError(f"invalid atlas spec: basins[{b.name}]: {exc.args[0]}") from None
                    except ScenarioError as exc:
                        raise AtlasSpecError(
                            f"invalid atlas spec: basins[{b.name}] ({b.x.key} = {xv!r}, "
                            f"{b.y.key} = {yv!r}) with designs[{des.name}]: {_one_line(exc)}"
                        ) from None
    plan._choose_vm_designs()
    return plan


def _axis_name(axis: Axis) -> str:
    return axis.label or axis.key.split(".")[-1]
