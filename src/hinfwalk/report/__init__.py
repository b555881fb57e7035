"""Stage 7 of the pipeline: the documents and figures made from results; it only reads them.

Everything here is given results (:class:`~hinfwalk.sim.result.SimResult` objects, the
summaries and tables the experiments write) and turns them into Markdown or
images; nothing here runs a simulation or decides what is run
(:mod:`hinfwalk.experiments` does, and calls these).

* :mod:`hinfwalk.report.paper`: ``report.md`` of ``hinfwalk reproduce``, the paper's claims beside what was
  measured (:func:`write_report`, :func:`claims_table`);
* :mod:`hinfwalk.report.figures`: the figures of section 5.4 (phase planes, Poincaré maps, joints, Riccati
  eigenvalues, estimation and tracking errors, speed recovery, gain profiles) and :func:`save_figure`;
* :mod:`hinfwalk.report.diagnosis_figures`: the figure of the estimation diagnosis;
* :mod:`hinfwalk.report.animate`: a GIF of a saved run (:func:`animate`);
* :mod:`hinfwalk.report.validation`: ``validation.md`` (:func:`validation_markdown`), and
  :mod:`hinfwalk.report.validation_figures` its figures;
* :mod:`hinfwalk.report.atlas`: ``atlas.md`` and the tables of ``hinfwalk atlas show`` (:func:`atlas_markdown`),
  and :mod:`hinfwalk.report.atlas_figures` the atlas's figures.

Every figure is a :class:`matplotlib.figure.Figure` on the Agg canvas (no
pyplot, the user's backend never changed), written atomically. Every name is
imported on first use, so that ``import hinfwalk.report`` loads neither
matplotlib nor the simulator.
"""

__all__ = [
    "write_report",
    "claims_table",
    "save_figure",
    "figure_estimation",
    "animate",
    "validation_markdown",
    "atlas_markdown",
]

_LAZY = {
    "write_report": ".paper",
    "claims_table": ".paper",
    "save_figure": ".figures",
    "figure_estimation": ".diagnosis_figures",
    "animate": ".animate",
    "validation_markdown": ".validation",
    "atlas_markdown": ".atlas",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
