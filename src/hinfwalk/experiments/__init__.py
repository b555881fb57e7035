"""Stage 7 of the pipeline: the paper's numerical experiments (section 5.4).

Public surface: scenario files (:mod:`hinfwalk.experiments.schema`,
:func:`load_scenario`, :func:`list_scenarios`), :func:`run_scenario`,
:func:`reproduce`, the figures (:mod:`hinfwalk.experiments.figures`) and the
animation (:mod:`hinfwalk.experiments.animate`).
"""
