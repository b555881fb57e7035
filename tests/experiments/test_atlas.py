"""The robustness atlas: spec validation, bisection, Parquet store, a small sweep on Dask, kill and resume,
a real ``dask scheduler`` + ``dask worker`` on localhost, and the CLI sub-app."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from hinfwalk.experiments.atlas import (
    FAMILIES,
    AtlasError,
    AtlasSpecError,
    list_specs,
    load_spec,
    make_plan,
    run_atlas,
    show_atlas,
    spec_from_dict,
)
from hinfwalk.experiments.atlas.families import Family
from hinfwalk.experiments.atlas.plan import Design, Search, set_path
from hinfwalk.experiments.atlas.store import RUN_SCHEMA, RunStore
from hinfwalk.experiments.atlas.worker import code_version

VENV_BIN = Path(sys.executable).parent
MIN_RUN_COLUMNS = {
    "design",
    "family",
    "magnitude",
    "survived",
    "steps",
    "fall_reason",
    "max_poincare_deviation",
    "time_10_steps",
    "case_digest",
}


def _spec(**changes) -> dict:
    d = {
        "name": "t",
        "steps": 3,
        "designs": [{"name": "hzd", "controller": {"type": "hzd"}}],
        "families": {"slope_down": {"hi": 8.0, "resolution": 2.0}},
    }
    d.update(changes)
    return d


def _plan(d: dict):
    return make_plan(spec_from_dict(d), code_version())


# ---- specs --------------------------------------------------------------------------------------------


def test_shipped_specs_validate():
    assert {"paper", "smoke"} <= set(list_specs())
    paper = make_plan(load_spec("paper"), code_version())
    names = {d.name for d in load_spec("paper").designs}
    assert {"hzd", "pd_luenberger", "hinf_paper", "hinf_robust"} <= names
    fams = set(load_spec("paper").families)
    assert {"slope_down", "slope_up", "hip_force", "impact_map", "measurement_sine"} <= fams
    assert len(paper.searches) >= 4 * 6
    assert paper.basins and any(d.grid for d in paper.designs.values())


def test_design_space_spec_is_two_heatmaps_of_the_robust_design():
    spec = load_spec("design_space")
    plan = make_plan(spec, code_version())
    assert [(g.name, g.x.key, g.y.key) for g in spec.grids] == [
        ("gamma_rho2", "controller.gamma", "controller.rho.2"),
        ("rho0_rho2", "controller.rho.0", "controller.rho.2"),
    ]
    assert {s.family.name for s in plan.searches} == {"slope_down"} and sum(
        1 for s in plan.searches if s.design.grid
    ) == 32
    robust = plan.baselines["hinf_robust"].scenario["controller"]
    from hinfwalk.control.config import ControllerConfig, controller_config

    assert ControllerConfig.from_table(robust, "rabbit") == controller_config(
        "hinf_output_feedback", "rabbit"
    )  # the robust default, written out
    # the design, the column gamma = 1e4 and the column rho0 = 10 are the same scenarios: 4 x 4 + 4 x 4 - 4 distinct
    # designs
    assert len({plan.search_case(s, "search", s.far).digest for s in plan.searches}) == 28


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"families": {"slope_sideways": {}}}, "families.slope_sideways"),
        ({"designs": [{"name": "x", "controller": {"type": "hzd", "gama": 1.0}}]}, r"designs\[x\].*controller\.gama"),
        ({"designs": [{"name": "x", "controler": {"type": "hzd"}}]}, r"designs\[x\].*controler"),
        ({"designs": [{"name": "x", "controller": {"type": "lqr"}}]}, r"designs\[x\].*controller\.type"),
        ({"designs": []}, "designs"),
        ({"families": {"slope_down": {"resolution": -0.5}}}, r"families\.slope_down\.resolution"),
        ({"families": {"slope_down": {"resolution": 0.0}}}, r"families\.slope_down\.resolution"),
        ({"families": {"slope_down": {"hi": -5.0}}}, r"families\.slope_down\.hi"),
        ({"families": {"hip_force": {"lo": -1.0, "hi": 5.0}}}, r"families\.hip_force\.lo"),
        ({"families": {"slope_down": {"lo": 5.0, "hi": 2.0}}}, r"families\.slope_down"),
        ({"families": {"slope_down": {"hi": 8.0, "resolution": 9.0}}}, r"families\.slope_down\.resolution"),
        ({"families": {"slope_down": {"hi": "steep"}}}, r"families\.slope_down\.hi"),
        ({"families": {"slope_down": {"designs": ["nope"]}}}, r"families\.slope_down\.designs"),
        ({"steps": 0}, "steps"),
        ({"probe_fractions": [1.5]}, r"probe_fractions\[0\]"),
        ({"designs": [{"name": "a", "controller": {"type": "hzd"}}, {"name": "a"}]}, r"designs\[a\]\.name"),
        ({"designs": [{"name": "a", "steps": 4}]}, r"designs\[a\]\.steps"),
        ({"engine": "gpu"}, "engine"),
        (
            {
                "grids": [
                    {
                        "name": "g",
                        "design": "nope",
                        "families": ["slope_down"],
                        "x": {"key": "controller.kp", "values": [1.0]},
                        "y": {"key": "controller.kd", "values": [1.0]},
                    }
                ]
            },
            r"grids\[g\]\.design",
        ),
        (
            {
                "basins": [
                    {
                        "name": "b",
                        "designs": ["nope"],
                        "x": {"key": "initial.deviation", "values": [0.0]},
                        "y": {"key": "initial.velocity_estimate_error", "values": [0.0]},
                    }
                ]
            },
            r"basins\[b\]\.designs",
        ),
        ({"stepz": 3}, "stepz"),
        ({"scan_points": 0}, "scan_points"),
        ({"scan_points": 2.5}, "scan_points"),
        ({"families": {"slope_down": {"scan_points": 0}}}, r"families\.slope_down\.scan_points"),
        ({"batch_size": 0}, "batch_size"),
    ],
)
def test_bad_specs_name_the_field(changes, field):
    with pytest.raises(AtlasSpecError, match=field):
        _plan(_spec(**changes))


@pytest.mark.parametrize(
    "changes, field",
    [
        # magnitudes the scenario schema rejects: caught when the plan is made, before any run
        ({"families": {"slope_down": {"hi": 40.0}}}, r"families\.slope_down\.hi: must be in \[0, 30\] deg"),
        (
            {"families": {"hip_force": {"hi": 2e5}}},
            r"families\.hip_force\.hi = 200000 N with designs\[hzd\].*disturbances\.hip_force",
        ),
        (
            {
                "families": {"impact_map": {"hi": 50.0, "resolution": 1.0}},
                "designs": [{"name": "hzd", "controller": {"type": "hzd", "kp": -1.0}}],
            },
            r"designs\[hzd\].*controller\.kp",
        ),
        (
            {
                "basins": [
                    {
                        "name": "b",
                        "x": {"key": "initial.deviation", "values": [0.0, 0.9]},
                        "y": {"key": "initial.velocity_estimate_error", "values": [0.0]},
                    }
                ]
            },
            r"basins\[b\].*initial\.deviation",
        ),
        (
            {
                "basins": [
                    {
                        "name": "b",
                        "x": {"key": "initial.wobble", "values": [0.0]},
                        "y": {"key": "initial.velocity_estimate_error", "values": [0.0]},
                    }
                ]
            },
            r"basins\[b\].*initial\.wobble",
        ),
        (
            {
                "grids": [
                    {
                        "name": "g",
                        "design": "hzd",
                        "families": ["slope_down"],
                        "x": {"key": "controller.kp", "values": [1.0]},
                        "y": {"key": "controller.rho.7", "values": [1.0]},
                    }
                ]
            },
            r"grids\[g\].*controller\.rho\.7",
        ),
    ],
)
def test_scenario_level_errors_name_the_spec_field(changes, field):
    with pytest.raises(AtlasSpecError, match=field):
        _plan(_spec(**changes))


def test_spec_file_errors(tmp_path):
    with pytest.raises(AtlasSpecError, match="does not exist"):
        load_spec(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [\n")
    with pytest.raises(AtlasSpecError, match="not valid TOML"):
        load_spec(bad)
    with pytest.raises(AtlasSpecError, match="no atlas spec named"):
        load_spec("no_such_spec")


def test_bad_spec_fails_before_any_work(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(AtlasSpecError, match=r"families\.slope_down\.resolution"):
        run_atlas(_bad_spec_file(tmp_path), out, progress="none")
    assert not out.exists()


def _bad_spec_file(tmp_path) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(
        'name = "bad"\n[[designs]]\nname = "hzd"\ncontroller = { type = "hzd" }\n[families.slope_down]\nresolution = '
        "-1.0\n"
    )
    return p


def test_unreachable_scheduler_is_an_error_before_any_work(tmp_path):
    out = tmp_path / "out"
    t = time.perf_counter()
    with pytest.raises(AtlasError, match=r"scheduler: cannot reach tcp://127\.0\.0\.1:9"):
        run_atlas("smoke", out, scheduler="tcp://127.0.0.1:9", progress="none", connect_timeout=1.0)
    assert time.perf_counter() - t < 20
    assert not out.exists()
    with pytest.raises(AtlasError, match="scheduler"):
        run_atlas("smoke", out, scheduler="not-an-address", progress="none")
    with pytest.raises(AtlasError, match="workers"):
        run_atlas("smoke", out, workers=0, progress="none")


# ---- families, cases, bisection -----------------------------------------------------------------------


def test_zero_magnitude_is_the_baseline_run():
    plan = _plan(
        _spec(
            families={
                f: {}
                for f in (
                    "slope_down",
                    "slope_up",
                    "alternating_slope",
                    "hip_force",
                    "hip_force_back",
                    "impact_map",
                    "measurement_sine",
                    "joint_friction_scale",
                    "sample_time",
                )
            }
        )
    )
    base = plan.baselines["hzd"].digest
    for s in plan.searches:
        assert plan.search_case(s, "search", s.safe).digest == base, s.family.name
        assert plan.search_case(s, "search", s.far).digest != base, s.family.name


def test_family_overrides_are_what_the_issue_says():
    def sc(name, m):
        return (
            _plan(_spec(families={name: {}}))
            .search_case(_plan(_spec(families={name: {}})).searches[0], "search", m)
            .scenario
        )

    assert sc("slope_down", 3.0)["terrain"]["slopes_deg"] == [-3.0]
    assert sc("slope_up", 3.0)["terrain"]["slopes_deg"] == [3.0]
    alt = sc("alternating_slope", 2.0)["terrain"]
    assert alt["slopes_deg"] == [-2.0, 2.0] and alt["repeat"] is True
    assert sc("hip_force", 7.0)["disturbances"]["hip_force"] == [7.0, 0.0]
    assert sc("hip_force_back", 7.0)["disturbances"]["hip_force"] == [-7.0, 0.0]
    assert sc("impact_map", 5.0)["disturbances"]["impact_perturbation"] == pytest.approx(0.05)
    assert sc("measurement_sine", 0.05)["disturbances"]["measurement_amplitude"] == pytest.approx(0.05)
    fr = sc("joint_friction_scale", 2.0)["disturbances"]
    assert fr["friction"] is True and fr["friction_scale"] == 2.0  # x the robot's joint_friction of (88)
    from hinfwalk.experiments.schema import scenario_from_dict

    assert scenario_from_dict({"name": "f", "disturbances": fr}).joint_friction() == pytest.approx(
        (0.0, 4.2, 2.04, 2.04, 4.2)
    )
    st = sc("sample_time", 10.0)
    assert (
        st["sample_time"] == pytest.approx(0.01) and "observer_substeps" not in st["controller"]
    )  # HZD has no observer
    obs = _plan(_spec(designs=[{"name": "pd", "controller": {"type": "pd_luenberger"}}], families={"sample_time": {}}))
    assert obs.search_case(obs.searches[0], "search", 10.0).scenario["controller"]["observer_substeps"] == 5


def test_imu_family_skips_designs_that_need_velocities():
    plan = _plan(
        _spec(
            designs=[
                {"name": "hzd", "controller": {"type": "hzd"}},
                {"name": "pd", "controller": {"type": "pd_luenberger"}},
            ],
            families={"imu_noise": {}},
        )
    )
    by = {s.design.name: s for s in plan.searches}
    assert by["hzd"].done and by["hzd"].skipped and "velocities" in by["hzd"].note
    assert not by["pd"].done
    assert plan.search_case(by["pd"], "search", 10.0).scenario["sensor"]["type"] == "imu"


def test_engine_auto_avoids_compiling_per_magnitude():
    basin = {
        "name": "b",
        "x": {"key": "initial.deviation", "values": [0.0, 0.01, 0.02, 0.03, 0.04]},
        "y": {"key": "initial.velocity_estimate_error", "values": [0.0, 0.1, 0.2, 0.3]},
    }
    grid = {
        "name": "g",
        "design": "hzd",
        "families": ["slope_down"],
        "x": {"key": "controller.kp", "values": [200.0]},
        "y": {"key": "controller.kd", "values": [20.0]},
    }
    plan = _plan(_spec(families={"slope_down": {}, "hip_force": {}, "torso_mass": {}}, basins=[basin], grids=[grid]))
    by = {(s.design.name, s.family.name): s for s in plan.searches}
    assert (
        plan.engine(plan.search_case(by[("hzd", "slope_down")], "search", 4.0)) == "c"
    )  # run-time magnitude: the design's compiled code
    assert (
        plan.engine(plan.search_case(by[("hzd", "hip_force")], "search", 4.0)) == "c"
    )  # a disturbance magnitude is a run-time parameter
    assert (
        plan.engine(plan.search_case(by[("hzd", "torso_mass")], "search", 4.0)) == "vm"
    )  # compiled magnitude (the plant): CasADi's VM
    assert plan.engine(plan.baselines["hzd"]) == "c" and plan.engine(plan.basins[0]) == "c"
    g = next(d for d in plan.designs.values() if d.grid == "g")
    assert (
        g.name in plan.vm_designs and plan.engine(plan.baselines[g.name]) == "vm"
    )  # too few cases to pay for a compilation
    assert all(plan.engine(c) == "c" for c in plan.baselines.values() if c.design == "hzd")
    forced = make_plan(spec_from_dict({**_spec(families={"torso_mass": {}}), "engine": "compiled"}), code_version())
    assert forced.engine(forced.search_case(forced.searches[0], "search", 4.0)) == "c"


def test_mu_search_stays_above_a_contact_aware_design_s_mu_c():
    plan = _plan(
        _spec(
            designs=[
                {"name": "robust", "controller": {"type": "hinf_output_feedback", "variant": "robust"}},
                {"name": "paper", "controller": {"type": "hinf_output_feedback", "variant": "paper"}},
            ],
            families={"mu": {}},
        )
    )
    by = {s.design.name: s for s in plan.searches}
    assert by["robust"].lo > 0.45 and "mu_c" in by["robust"].note and by["robust"].far == by["robust"].lo
    assert by["paper"].lo == FAMILIES["mu"].lo and not by["paper"].note
    assert plan.search_case(by["paper"], "search", 0.3).scenario["terrain"]["friction_coefficient"] == 0.3


def _drive(search: Search, threshold: float, above_survives: bool = False) -> int:
    """Feed a search a monotone outcome; returns the number of evaluations."""
    n = 0
    while not search.done:
        reqs = search.requests()
        assert reqs, "a search that is not done must request something"
        for _kind, m in reqs:
            ok = (m >= threshold) if above_survives else (m <= threshold)
            search.feed(
                m,
                {
                    "survived": ok,
                    "fall_reason": None if ok else f"fell at {m}",
                    "max_poincare_deviation": 0.1 * m,
                    "time_10_steps": 5.0,
                },
            )
            n += 1
    return n


def _design():
    return Design("d", "d", {})


def test_bisection_finds_the_threshold_to_the_resolution():
    fam = FAMILIES["hip_force"]
    s = Search(_design(), fam, 0.0, 16.0, 0.25, (0.5, 0.8))
    n = _drive(s, threshold=3.3)
    r = s.result()
    assert r["max_magnitude"] <= 3.3 < r["first_failure"]
    assert r["first_failure"] - r["max_magnitude"] <= 0.25
    assert r["fall_reason"] == f"fell at {r['first_failure']}"
    assert n == r["evaluations"] <= s.max_evaluations() == 2 + 6 + 2
    assert len(r["probe_magnitudes"]) == 2 and all(m < r["max_magnitude"] for m in r["probe_magnitudes"])
    assert r["claim_met"] is False  # the paper's 5 N


def test_bisection_edge_cases():
    fam = FAMILIES["slope_up"]
    s = Search(_design(), fam, 0.0, 16.0, 0.25, (0.5,))
    _drive(s, threshold=-1.0)  # even the safe end falls
    r = s.result()
    assert (
        r["max_magnitude"] is None
        and r["first_failure"] is None
        and r["evaluations"] == 1
        and r["fall_reason"] == "fell at 0.0"
    )
    s = Search(_design(), fam, 0.0, 16.0, 0.25, (0.5,))
    _drive(s, threshold=99.0)  # the far end survives
    r = s.result()
    assert r["capped"] and r["max_magnitude"] == 16.0 and r["first_failure"] is None
    assert r["probe_magnitudes"] == [8.0] and r["claim_met"] is True


def test_direction_min_searches_down_from_the_safe_end():
    fam = Family(
        "fake_mu",
        "smallest mu",
        "",
        lambda m: {},
        lo=0.0,
        hi=1.0,
        resolution=0.01,
        domain=(0.0, 2.0),
        direction="min",
        claim=0.3,
    )
    s = Search(_design(), fam, 0.05, 1.05, 0.015625, (0.5,))
    _drive(s, threshold=0.37, above_survives=True)
    r = s.result()
    assert r["max_magnitude"] >= 0.37 > r["first_failure"] and r["max_magnitude"] - r["first_failure"] <= 0.015625
    assert r["probe_magnitudes"][0] > r["max_magnitude"]  # probes lie in the survived region (above)
    assert r["claim_met"] is False


def test_probe_reuses_an_evaluated_magnitude_within_the_tolerance():
    # threshold 4.3 on [0, 16] by 0.25: 0 ok, 16 x, 8 x, 4 ok, 6 x, 5 x, 4.5 x, 4.25 ok -> 4.25, fails at 4.5
    s = Search(_design(), FAMILIES["hip_force"], 0.0, 16.0, 0.25, (0.9,), probe_tolerance=0.2)
    n = _drive(s, threshold=4.3)
    r = s.result()
    assert (r["max_magnitude"], r["first_failure"]) == (4.25, 4.5)
    assert r["probe_magnitudes"] == [4.0] and n == 8  # 0.9 x 4.25 = 3.825: the run at 4 stands in for it
    s = Search(_design(), FAMILIES["hip_force"], 0.0, 16.0, 0.25, (0.9,), probe_tolerance=0.0)
    assert _drive(s, threshold=4.3) == 9 and s.result()["probe_magnitudes"] == [3.825]


def _drive_with(search: Search, survives) -> list[list[float]]:
    """Feed a search ``survives(m)``; returns the magnitudes of each round of requests."""
    rounds = []
    while not search.done:
        reqs = search.requests()
        assert reqs, "a search that is not done must request something"
        rounds.append([m for _, m in reqs])
        for _, m in reqs:
            ok = survives(m)
            search.feed(
                m,
                {
                    "survived": ok,
                    "fall_reason": None if ok else f"fell at {m}",
                    "max_poincare_deviation": 0.01 * m,
                    "time_10_steps": 5.0,
                },
            )
    return rounds


def test_scan_before_bisect_reports_the_first_failure_of_a_non_monotone_response():
    # the robust H-inf output feedback's down-slope: falls at 19-20 deg, walks 21-23 deg, falls beyond
    walks = lambda a: a < 19.0 or 21.0 <= a < 24.0  # noqa: E731
    s = Search(_design(), FAMILIES["slope_down"], 0.0, 30.0, 0.25, (0.5,), scan_points=30, probe_tolerance=0.1)
    rounds = _drive_with(s, walks)
    assert rounds[0] == [0.0] and rounds[1] == [
        float(k) for k in range(1, 31)
    ]  # the safe end, then the whole scan at once
    r = s.result()
    assert r["max_magnitude"] == 18.75 and r["first_failure"] == 19.0 and r["fall_reason"] == "fell at 19.0"
    assert r["survived_beyond"] == [21.0, 22.0, 23.0] and "not monotone" in r["note"] and "21, 22, 23 deg" in r["note"]
    assert all(len(x) == 1 for x in rounds[2:-1])  # the bisection: one magnitude at a time, in [18, 19]
    assert all(18.0 < x[0] < 19.0 for x in rounds[2:-1])
    assert (
        r["probe_magnitudes"] == [9.0] and r["evaluations"] <= s.max_evaluations()
    )  # a scanned magnitude stands in for the probe
    # plain bisection (scan_points = 1) lands on the walking island: 30 x, 15 ok, 22.5 ok, 26.25 x, ... -> 23.75
    b = Search(_design(), FAMILIES["slope_down"], 0.0, 30.0, 0.25, (0.5,), scan_points=1)
    _drive_with(b, walks)
    assert b.result()["max_magnitude"] > 21.0 and b.result()["survived_beyond"] == []


def test_scan_edge_cases_and_the_min_direction():
    s = Search(_design(), FAMILIES["hip_force"], 0.0, 16.0, 0.5, (0.5,), scan_points=4)
    rounds = _drive_with(s, lambda m: True)  # everything survives: capped after the scan, no bisection
    assert rounds[1] == [4.0, 8.0, 12.0, 16.0] and s.result()["capped"] and s.result()["max_magnitude"] == 16.0
    s = Search(_design(), FAMILIES["hip_force"], 0.0, 16.0, 0.5, (0.5,), scan_points=4)
    _drive_with(s, lambda m: m < 1.0)  # the first scanned magnitude fails: bisection in [0, 4]
    r = s.result()
    assert (r["max_magnitude"], r["first_failure"]) == (0.5, 1.0) and r["survived_beyond"] == []
    s = Search(_design(), FAMILIES["hip_force"], 0.0, 16.0, 0.5, (0.5,), scan_points=4)
    assert (
        _drive_with(s, lambda m: False) == [[0.0]] and s.result()["max_magnitude"] is None
    )  # the safe end falls: no scan
    fam = Family(
        "fake_mu", "smallest mu", "", lambda m: {}, lo=0.0, hi=1.0, resolution=0.01, domain=(0.0, 2.0), direction="min"
    )
    s = Search(_design(), fam, 0.05, 1.05, 0.015625, (0.5,), scan_points=4)
    rounds = _drive_with(s, lambda m: m >= 0.37 or 0.1 < m < 0.2)  # a survived island below the first failure
    assert rounds[1] == [0.8, 0.55, 0.3, 0.05]  # scanned down from the safe end
    r = s.result()
    assert r["max_magnitude"] >= 0.37 > r["first_failure"] >= 0.3 and r["survived_beyond"] == []
    with pytest.raises(ValueError, match="scan_points"):
        Search(_design(), fam, 0.05, 1.05, 0.015625, (0.5,), scan_points=0)


def test_spec_scan_points_reach_the_searches():
    plan = _plan(
        _spec(
            scan_points=4, families={"slope_down": {"hi": 8.0, "resolution": 0.5, "scan_points": 16}, "hip_force": {}}
        )
    )
    by = {s.family.name: s for s in plan.searches}
    assert by["slope_down"].scan_points == 16 and by["slope_down"].scan == [0.5 * k for k in range(1, 17)]
    assert by["hip_force"].scan_points == 4 and by["hip_force"].max_evaluations() == 1 + 4 + 5 + 3


def test_imu_family_sets_the_observer_as_the_imu_scenarios_do():
    from hinfwalk.experiments.schema import load_scenario

    shipped = [load_scenario(n) for n in ("imu_1pct", "imu_10pct")]
    plan = _plan(
        _spec(
            designs=[
                {"name": "pd", "controller": {"type": "pd_luenberger"}},
                {"name": "hinf", "controller": {"type": "hinf_output_feedback", "sigma_y": 2e-3}},
            ],
            families={"imu_noise": {}},
        )
    )
    by = {s.design.name: s for s in plan.searches}
    for m in (0.0, 10.0):
        sc = plan.search_case(by["pd"], "search", m).scenario
        assert (
            list(sc["controller"]["sigma_y"])
            == list(shipped[0].controller.sigma_y)
            == list(shipped[1].controller.sigma_y)
        )
        assert {k: sc["sensor"][k] for k in ("type", "precision", "range_g", "noise_mode")} == {
            k: getattr(shipped[0].sensor, k) for k in ("type", "precision", "range_g", "noise_mode")
        }
        assert sc["sensor"]["q1_noise"] == pytest.approx(m / 100)
    assert list(plan.search_case(by["hinf"], "search", 5.0).scenario["controller"]["sigma_y"]) == [
        0.15,
        2e-3,
        2e-3,
        2e-3,
        2e-3,
    ]  # encoders: the design's own


_OUTCOME_KEYS = (
    "survived",
    "status",
    "steps",
    "fall_reason",
    "max_poincare_deviation",
    "final_poincare_deviation",
    "time_10_steps",
    "end_time",
    "min_normal_force",
    "max_friction_ratio",
    "max_torque",
)


def test_batched_cases_equal_single_runs_bit_for_bit():
    """One task per group: run-time magnitudes, initial conditions and slopes in one run_batch; every
    outcome is the one-case path's (a fresh simulator per case, runner.run_scenario), to the last bit."""
    from hinfwalk.experiments.atlas.worker import evaluate_case, evaluate_cases

    spec = _spec(
        steps=2,
        designs=[
            {"name": "hzd", "controller": {"type": "hzd"}},
            {"name": "pd", "controller": {"type": "pd_luenberger", "variant": "paper"}},
        ],
        families={
            "hip_force": {"hi": 48.0, "resolution": 6.0, "scan_points": 4, "designs": ["hzd"]},
            "slope_down": {"hi": 16.0, "resolution": 4.0, "scan_points": 4, "designs": ["hzd"]},
        },
        basins=[
            {
                "name": "b",
                "designs": ["pd"],
                "x": {"key": "initial.deviation", "values": [0.0, 0.08]},
                "y": {"key": "initial.velocity_estimate_error", "values": [-0.3, 0.2]},
            }
        ],
    )
    plan = _plan(spec)
    by = {s.family.name: s for s in plan.searches}
    groups = [("c", [plan.search_case(by[f], "search", m) for m in by[f].scan]) for f in ("hip_force", "slope_down")]
    groups.append(("vm", plan.basins))  # an observer: each point's initial estimate is its initial controller state
    for engine, cases in groups:
        outs = evaluate_cases(
            {"engine": engine, "cases": [{"digest": c.digest, "scenario": c.scenario} for c in cases]}
        )
        for c, o in zip(cases, outs):
            ref = evaluate_case({"digest": c.digest, "scenario": c.scenario, "engine": engine})
            assert o["status"] != "error", o["fall_reason"]
            assert {k: o[k] for k in _OUTCOME_KEYS} == {k: ref[k] for k in _OUTCOME_KEYS}, (
                c.family,
                c.magnitude,
                c.x,
                c.y,
            )
            assert o["task_runs"] == len(cases) and o["digest"] == c.digest
        assert [o["simulator_reused"] for o in outs] == [False] + [True] * (len(cases) - 1)
        assert all(o["batch"] == len(cases) for o in outs)  # slopes too: each run of the batch has its own terrain
    assert {o["survived"] for o in outs} and any(
        not o["survived"]
        for o in evaluate_cases(
            {"engine": "c", "cases": [{"digest": c.digest, "scenario": c.scenario} for c in groups[0][1]]}
        )
    )


def test_set_path_sets_a_list_entry():
    full = {"controller": {"rho": [1.0, 200.0, 10.0], "gamma": 1e4}}
    assert set_path({}, "controller.rho.2", 3.0, full) == {"controller": {"rho": [1.0, 200.0, 3.0]}}
    assert set_path({"controller": {"type": "hzd"}}, "controller.kp", 5.0, full) == {
        "controller": {"type": "hzd", "kp": 5.0}
    }
    with pytest.raises(KeyError):
        set_path({}, "controller.rho.5", 3.0, full)


def test_grid_points_are_designs():
    d = _spec(
        grids=[
            {
                "name": "g",
                "design": "hzd",
                "families": ["slope_down"],
                "x": {"key": "controller.kp", "values": [200.0, 400.0]},
                "y": {"key": "controller.kd", "values": [20.0, 40.0]},
            }
        ]
    )
    plan = _plan(d)
    grid = [x for x in plan.designs.values() if x.grid == "g"]
    assert len(grid) == 4 and {(x.grid_x, x.grid_y) for x in grid} == {
        (200.0, 20.0),
        (200.0, 40.0),
        (400.0, 20.0),
        (400.0, 40.0),
    }
    assert plan.baselines[grid[0].name].scenario["controller"]["kp"] == grid[0].grid_x
    assert sum(1 for s in plan.searches if s.design.grid == "g") == 4


# ---- store ---------------------------------------------------------------------------------------------


def _row(i: int, digest: str | None = None) -> dict:
    return {
        "row_key": f"r{i}",
        "case_digest": digest or f"d{i}",
        "spec": "t",
        "kind": "search",
        "design": "hzd",
        "family": "slope_down",
        "magnitude": float(i),
        "survived": True,
        "status": "completed",
        "steps": 3,
        "steps_required": 3,
        "reused": False,
    }


def test_store_partitions_are_atomic_and_deduplicated(tmp_path):
    st = RunStore(tmp_path)
    st.append([_row(1), _row(2)])
    st.append([_row(2), _row(3)])  # r2 already stored: dropped
    (tmp_path / "runs" / ".part-tmp.parquet.tmp").write_bytes(b"half a file")  # a temporary file of a killed writer
    (tmp_path / "runs" / "part-broken.parquet").write_bytes(b"not parquet")  # a damaged partition: skipped
    again = RunStore(tmp_path)
    assert again.load() == 3 and set(again.by_digest) == {"d1", "d2", "d3"}
    (tmp_path / "runs" / "part-broken.parquet").unlink()
    merged = again.compact()
    assert [p.name for p in again.partitions()] == [merged.name]
    table = pq.read_table(tmp_path / "runs")
    assert table.num_rows == 3 and table.schema.names == RUN_SCHEMA.names


def test_store_retries_errors(tmp_path):
    st = RunStore(tmp_path)
    st.append([{**_row(1), "status": "error", "survived": False, "fall_reason": "error: worker lost"}])
    again = RunStore(tmp_path)
    again.load()
    assert "d1" not in again.by_digest and "r1" not in again.row_keys  # an error is run again on resume ...
    again.append([_row(1)])
    third = RunStore(tmp_path)
    third.load()
    assert third.by_digest["d1"]["status"] == "completed" and len(third.read_rows()) == 1  # ... and its row replaced


# ---- Dask: a small sweep, resume -----------------------------------------------------------------------


def test_small_atlas_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "atlas"
    res = run_atlas("smoke", out, workers=2, progress="lines")
    lines = capsys.readouterr().out
    assert "hzd x slope_down:" in lines and "hzd x impact_map:" in lines and "basin initial x hzd" in lines
    assert res.executed > 0 and res.timing["runs"] == res.executed
    runs = pq.read_table(out / "runs")
    assert MIN_RUN_COLUMNS <= set(runs.schema.names)
    rows = runs.to_pylist()
    assert all(r["steps_required"] == 3 for r in rows)
    assert {r["kind"] for r in rows} >= {"baseline", "search", "basin"}
    assert all(r["survived"] == (r["status"] == "completed") for r in rows)
    executed = [r for r in rows if not r["reused"]]
    assert any(
        r["batch"] > 1 and r["family"] == "impact_map" for r in executed
    )  # a run-time magnitude: its scan in one run_batch
    assert any(
        r["simulator_reused"] and r["family"] == "slope_down" for r in executed
    )  # slopes: one simulator, run after run
    assert res.timing["tasks"] < res.executed and res.timing["simulator_reuse_fraction"] > 0.5
    best = pq.read_table(out / "max_magnitude.parquet").to_pylist()
    pairs = [(r["design"], r["family"]) for r in best]
    assert len(pairs) == len(set(pairs))
    assert {("hzd", "slope_down"), ("hzd", "impact_map")} <= set(pairs)
    for r in best:
        if r["first_failure"] is not None:
            assert r["first_failure"] - r["max_magnitude"] <= r["resolution"] + 1e-9
            failing = [
                x
                for x in rows
                if x["design"] == r["design"] and x["family"] == r["family"] and x["magnitude"] == r["first_failure"]
            ]
            assert failing and not failing[0]["survived"] and failing[0]["fall_reason"] == r["fall_reason"]
    assert len(pq.read_table(out / "basins.parquet")) == 4
    md = (out / "atlas.md").read_text()
    info = json.loads((out / "atlas.json").read_text())
    for key, name in info["figures"].items():
        assert not name.startswith("FAILED"), (key, name)
        assert (out / name).stat().st_size > 5000 and f"]({name})" in md
    assert {"family_slope_down", "family_impact_map", "grid_hzd_gains_slope_down", "basin_initial"} <= set(
        info["figures"]
    )
    shown = show_atlas(out, as_json=True)
    assert json.loads(capsys.readouterr().out)["max_magnitude"][0]["design"] == shown[0]["design"]
    # resume: nothing runs again, the same results
    again = run_atlas("smoke", out, workers=1, progress="none", figures=False)
    assert again.executed == 0
    assert [(r["design"], r["family"], r["max_magnitude"]) for r in again.max_magnitude] == [
        (r["design"], r["family"], r["max_magnitude"]) for r in res.max_magnitude
    ]


KILL_SPEC = """
name = "killme"
steps = 3
probe_fractions = [0.5]
batch_size = 2                    # small tasks: a partition every few runs
[[designs]]
name = "hzd"
controller = {{ type = "hzd" }}
[families.impact_map]
hi = 40.0
resolution = 2.5
[[basins]]
name = "grid"
x = {{ key = "initial.deviation", values = {xs} }}
y = {{ key = "initial.velocity_estimate_error", values = [0.0, 0.1, 0.2] }}
"""


def _children(pid: int) -> list[int]:
    import psutil

    try:
        return [c.pid for c in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _wait_gone(pids, timeout=20.0) -> list[int]:
    import psutil

    deadline = time.time() + timeout
    alive = list(pids)
    while alive and time.time() < deadline:
        alive = [p for p in alive if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
        time.sleep(0.2)
    return alive


def test_killed_sweep_resumes(tmp_path):
    spec = tmp_path / "killme.toml"
    spec.write_text(KILL_SPEC.format(xs=[round(0.005 * i, 3) for i in range(16)]))
    out = tmp_path / "atlas"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hinfwalk.experiments.atlas",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "1",
            "--progress",
            "lines",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 90
        workers = []
        while time.time() < deadline:
            parts = list((out / "runs").glob("part-*.parquet")) if (out / "runs").exists() else []
            workers = _children(proc.pid) or workers
            if len(parts) >= 4:
                break
            assert proc.poll() is None, proc.stdout.read().decode()
            time.sleep(0.05)
        else:
            pytest.fail("the sweep wrote no results in 90 s")
        workers = _children(proc.pid) or workers
        proc.send_signal(signal.SIGKILL)  # no clean-up of any kind
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert workers, "the local cluster's worker processes were not seen"
    assert not _wait_gone(workers), "worker processes outlived their parent"
    assert not (out / "max_magnitude.parquet").exists()  # it was killed mid-sweep
    before = RunStore(out)
    n_before = before.load()
    assert n_before >= 4 and before.by_digest
    res = run_atlas(spec, out, workers=1, progress="none", figures=False)
    after = RunStore(out)
    after.load()
    rows = after.read_rows()
    assert len({r["row_key"] for r in rows}) == len(rows)
    executed_digests = {r["case_digest"] for r in rows if not r["reused"]}
    assert res.executed == len(executed_digests - set(before.by_digest))  # only the missing cases ran
    assert res.executed < len(executed_digests)
    assert len(res.basins) == 16 * 3 and all(b["status"] for b in res.basins)
    assert res.max_magnitude[0]["evaluations"] >= 3


# ---- a real dask scheduler and worker on localhost -----------------------------------------------------


def _start(cmd, **kw):
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True, **kw)


def test_existing_scheduler_with_a_real_worker(tmp_path, monkeypatch):
    dask = VENV_BIN / "dask"
    if not dask.exists():
        pytest.skip("the dask command is not installed next to this Python")
    sched_file = tmp_path / "scheduler.json"
    sched = _start(
        [
            str(dask),
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(sched_file),
        ]
    )
    worker = None
    try:
        deadline = time.time() + 60
        address = None
        while address is None and time.time() < deadline:
            assert sched.poll() is None, sched.stderr.read().decode()
            try:
                address = json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):  # not written yet, or half written
                time.sleep(0.1)
        assert address, "the scheduler wrote no address in 60 s"
        assert address.startswith("tcp://127.0.0.1:")
        worker = _start(
            [
                str(dask),
                "worker",
                address,
                "--nworkers",
                "1",
                "--nthreads",
                "1",
                "--no-dashboard",
                "--name",
                "atlas-test-worker",
            ]
        )
        res = run_atlas("smoke", tmp_path / "a", scheduler=address, progress="none")
        assert res.executed > 0
        rows = pq.read_table(tmp_path / "a" / "runs").to_pylist()
        pids = {r["worker"].rsplit(":", 1)[1] for r in rows if not r["reused"]}
        assert str(os.getpid()) not in pids and len(pids) == 1  # every run on the one external worker
        # the same through $DASK_SCHEDULER_ADDRESS
        monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", address)
        res2 = run_atlas("smoke", tmp_path / "b", progress="none")
        assert (
            res2.executed == res.executed
            and "scheduler " + address in json.loads((tmp_path / "b" / "atlas.json").read_text())["cluster"]
        )
        assert [r["max_magnitude"] for r in res2.max_magnitude] == [r["max_magnitude"] for r in res.max_magnitude]
    finally:
        for p in (worker, sched):
            if p is not None and p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in (worker, sched):
            if p is not None:
                try:
                    p.wait(20)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)


# ---- CLI -----------------------------------------------------------------------------------------------


def _mounted_app():
    """The sub-app mounted the way hinfwalk.cli will mount it."""
    import typer

    from hinfwalk.experiments.atlas.cli import atlas_app

    app = typer.Typer(no_args_is_help=True, add_completion=False)

    @app.command("other")
    def other():  # a second command, so that ``atlas`` is a sub-command as in hinfwalk.cli
        pass

    app.add_typer(atlas_app, name="atlas")
    return app


def test_cli_errors_are_one_line_and_exit_2(tmp_path):
    from typer.testing import CliRunner

    app = _mounted_app()
    r = CliRunner().invoke(app, ["atlas", str(_bad_spec_file(tmp_path)), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "families.slope_down.resolution" in r.output and r.output.strip().count("\n") == 0, (
        r.output
    )
    r = CliRunner().invoke(
        app, ["atlas", "smoke", "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9", "--timeout", "1"]
    )
    assert r.exit_code == 2 and "scheduler" in r.output, r.output
    bad = tmp_path / "bad_design.toml"
    bad.write_text(
        'name = "bad"\n[[designs]]\nname = "hzd"\ncontroller = { type = "hzd", gama = 1.0 }\n[families.slope_down]\n'
    )
    r = CliRunner().invoke(app, ["atlas", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "designs[hzd]" in r.output and "controller.gama" in r.output, r.output
    r = CliRunner().invoke(app, ["atlas", "show", str(tmp_path)])
    assert r.exit_code == 2 and "max_magnitude.parquet" in r.output
    r = CliRunner().invoke(app, ["atlas", "--help"])
    assert r.exit_code == 0 and "show" in r.output


def test_cli_show(tmp_path):
    from typer.testing import CliRunner

    from hinfwalk.experiments.atlas.store import MAX_SCHEMA, write_table

    row = {
        "spec": "t",
        "design": "hzd",
        "design_label": "HZD",
        "family": "slope_down",
        "family_label": "down",
        "unit": "deg",
        "direction": "max",
        "lo": 0.0,
        "hi": 8.0,
        "resolution": 2.0,
        "baseline_survived": True,
        "max_magnitude": 2.0,
        "capped": False,
        "first_failure": 4.0,
        "fall_reason": "stance foot slipped at t = 0.6 s",
        "evaluations": 4,
        "probe_magnitudes": [1.0],
        "probe_survived": [True],
        "probe_max_poincare_deviation": [0.05],
        "probe_time_10_steps": [None],
        "paper_claim": 2.0,
        "claim_met": True,
        "note": "",
    }
    write_table(tmp_path / "max_magnitude.parquet", [row], MAX_SCHEMA)
    app = _mounted_app()
    r = CliRunner().invoke(app, ["atlas", "show", str(tmp_path)])
    assert r.exit_code == 0 and "slope_down" in r.output and "2 deg" in r.output
    r = CliRunner().invoke(app, ["atlas", "show", str(tmp_path), "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["max_magnitude"][0]["first_failure"] == 4.0


def test_local_workers_keep_glibcs_memory_trimming():
    """Dask's nanny would start them with MALLOC_TRIM_THRESHOLD_=65536, under which a synthesis runs ~1.4x slower."""
    import os

    from distributed import Client

    from hinfwalk.experiments.tasks import _local_cluster

    cluster = _local_cluster(1)
    try:
        with Client(cluster) as client:
            seen = client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_")
            threads = client.run(os.environ.get, "OMP_NUM_THREADS")
    finally:
        cluster.close()
    assert list(seen.values()) == [None]
    assert list(threads.values()) == ["1"]  # the rest of Dask's worker environment is kept
