"""Robustness atlas: designs x disturbance families, the largest magnitude each design survives.

``hinfwalk atlas SPEC --out DIR`` (or :func:`run_atlas`) reads a validated TOML
spec (:mod:`~hinfwalk.experiments.atlas.spec`; shipped: ``paper``,
``design_space``, ``smoke``), finds, for each (design, family), the magnitude
of the disturbance (:data:`~hinfwalk.experiments.atlas.families.FAMILIES`) up
to which the design still completes N steps (a coarse scan, then bisection
below its first failure: :class:`~hinfwalk.experiments.atlas.plan.Search`),
runs basins of initial conditions, and writes Parquet rows as results arrive
(resumable), figures and ``atlas.md``. The cases run as tasks of the task
runner (:mod:`hinfwalk.experiments.tasks`: a local process pool by default, or
Dask; :mod:`~hinfwalk.experiments.atlas.execute` drives them); the cases of a task share one
simulator and, where only run-time magnitudes or initial conditions differ,
one ``run_batch`` call (:mod:`~hinfwalk.experiments.atlas.worker`).

>>> from hinfwalk.experiments.atlas import run_atlas, show_atlas   # doctest: +SKIP
>>> res = run_atlas("smoke", "out/atlas-smoke", workers=2)          # doctest: +SKIP
>>> show_atlas("out/atlas-smoke")                                   # doctest: +SKIP
"""

__all__ = [
    "run_atlas",
    "show_atlas",
    "AtlasResult",
    "AtlasSpec",
    "AtlasSpecError",
    "AtlasError",
    "FAMILIES",
    "Family",
    "family_names",
    "load_spec",
    "spec_from_dict",
    "list_specs",
    "make_plan",
]

# imported on first use: ``hinfwalk.experiments.atlas.cli`` (mounted by the command line) stays light
_LAZY = {
    "AtlasError": ".execute",
    "FAMILIES": ".families",
    "Family": ".families",
    "family_names": ".families",
    "make_plan": ".plan",
    "AtlasResult": ".run",
    "run_atlas": ".run",
    "show_atlas": ".run",
    "AtlasSpec": ".spec",
    "AtlasSpecError": ".spec",
    "list_specs": ".spec",
    "load_spec": ".spec",
    "spec_from_dict": ".spec",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
