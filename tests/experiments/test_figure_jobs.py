"""The figure plan of `hinfwalk reproduce`: which jobs, in which order, and that planning needs no synthesis."""

from types import SimpleNamespace

from hinfwalk.experiments.reproduce import _figure_jobs
from hinfwalk.report import figures as F

DESIGN_FIGURES = ["fig03_riccati_eigenvalues", "fig03b_riccati_eigenvalues_robust", "fig_gains_near_impact"]


class _Synth:
    """A synthesis stage that counts the calls of ``get`` and hands out labelled stand-in designs."""

    digest = "synthesis-digest"

    def __init__(self):
        self.gets = 0

    def get(self):
        self.gets += 1
        return SimpleNamespace(state_feedback=lambda cfg: SimpleNamespace(riccati=("riccati", cfg.jump)))


def _run(name, result):
    return SimpleNamespace(scenario=SimpleNamespace(name=name, digest=lambda: f"digest-{name}"), result=result)


def test_without_runs_only_the_design_figures_and_no_synthesis(gait, tmp_path):
    synth = _Synth()
    jobs = _figure_jobs(gait, synth, {}, {}, {}, tmp_path, None)
    assert [key for key, _, _ in jobs] == DESIGN_FIGURES
    assert all(inputs == synth.digest for _, inputs, _ in jobs)
    assert synth.gets == 0  # the designs are needed to draw, not to plan (a resumed run never builds them)


def test_a_design_figure_asks_for_the_synthesis_when_drawn(gait, tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(F, "riccati_eigenvalues", lambda *a, **kw: calls.append((a, kw)))
    synth = _Synth()
    jobs = dict((key, draw) for key, _, draw in _figure_jobs(gait, synth, {}, {}, {}, tmp_path, None))
    jobs["fig03_riccati_eigenvalues"](tmp_path / "fig03.png")
    jobs["fig03b_riccati_eigenvalues_robust"](tmp_path / "fig03b.png")
    assert synth.gets == 2
    (args_paper, kw_paper), (args_robust, kw_robust) = calls
    assert args_paper[0][0] == "riccati" and args_robust[0][0] == "riccati"
    assert args_paper[0][1] != args_robust[0][1]  # the paper's jump against the robust design's
    assert kw_paper["path"] == tmp_path / "fig03.png" and kw_paper["steps"] == 2


def test_the_undisturbed_walk_adds_figs_4_to_6_after_fig_3(gait, hzd_walk, tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(F, "poincare_map", lambda runs, g, **kw: calls.append((runs, kw["path"])))
    runs = {"undisturbed": _run("undisturbed", hzd_walk)}
    jobs = _figure_jobs(gait, _Synth(), runs, {}, {}, tmp_path, None)
    keys = [key for key, _, _ in jobs]
    assert keys == [
        *DESIGN_FIGURES[:2],
        "fig04_phase_plane_undisturbed",
        "fig05_poincare_undisturbed",
        "fig06_joints_undisturbed",
        DESIGN_FIGURES[2],
    ]
    inputs = dict((key, inp) for key, inp, _ in jobs)
    # no saved file in tmp_path: no size/time stamp; no paper run: None in its place
    assert inputs["fig04_phase_plane_undisturbed"] == [["undisturbed", "digest-undisturbed", None]]
    assert inputs["fig05_poincare_undisturbed"] == [["undisturbed", "digest-undisturbed", None], None]
    dict((key, draw) for key, _, draw in jobs)["fig05_poincare_undisturbed"](tmp_path / "fig05.png")
    assert calls == [([("H-inf output feedback", hzd_walk)], tmp_path / "fig05.png")]
