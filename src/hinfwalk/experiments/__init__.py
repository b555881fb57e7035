"""Stage 8 of the pipeline: the paper's numerical experiments (section 5.4) and beyond.

Public surface: scenario files (:class:`Scenario`, :func:`load_scenario`,
:func:`list_scenarios`, :func:`scenario_from_dict`, :class:`ScenarioError`),
:func:`run_scenario` and :class:`ScenarioRun`,
:func:`reproduce`, :func:`validate` (MuJoCo beside the rigid simulator),
:func:`run_atlas` (robustness sweeps on Dask). Their documents and figures
(report.md, validation.md, atlas.md, the paper's figures, GIFs) are drawn by
:mod:`hinfwalk.report` from the results.

Every name is imported on first use, so that ``import hinfwalk.experiments``
(and the command line, which mounts ``hinfwalk.experiments.atlas.cli``) stays
light: the pipeline's stages load when a scenario is first read or run.
"""

__all__ = [
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "list_scenarios",
    "scenario_from_dict",
    "run_scenario",
    "ScenarioRun",
    "reproduce",
    "validate",
    "run_atlas",
]

_LAZY = {
    "Scenario": ".schema",
    "ScenarioError": ".schema",
    "load_scenario": ".schema",
    "list_scenarios": ".schema",
    "scenario_from_dict": ".schema",
    "run_scenario": ".runner",
    "ScenarioRun": ".runner",
    "reproduce": ".reproduce",
    "validate": ".validate",
    "run_atlas": ".atlas",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
