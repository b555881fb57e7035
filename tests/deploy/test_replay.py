"""Export -> compile -> replay: the C library gives the simulator's torques, and it walks the robot.

Tolerances. The library evaluates the expression graph the simulator evaluates
(CasADi's code generation of the same functions), in IEEE binary64 with
``-std=c99`` (which forbids contracting a * b + c into a fused multiply-add): on
x86-64 with gcc the replay is bit-exact (measured: 0 N m for every design). The
tolerance admits the one difference a conforming compiler may legitimately make,
contraction into FMA (the default on ARM64, or ``-ffp-contract=fast``): measured
with ``-mfma -ffp-contract=fast`` on these runs, at most 7.6e-12 N m of torque and
1.5e-14 of the state (relative) after 1400 samples through the observer. The bounds,
1e-9 N m (1e-11 of the 100-150 N m torques) and 1e-12, are 100x those; a real
fault (a table row off, a missed or late reset) is off by more than 1e-3 N m
(``test_a_late_impact_flag_is_seen``).
"""

import dataclasses

import numpy as np
import pytest

from hinfwalk.deploy import LibraryController, replay
from hinfwalk.deploy.replay import sample_rows
from hinfwalk.experiments.runner import build, plant_model, scenario_options
from hinfwalk.sim import Simulator

#: every controller type in both variants on RABBIT, and the H-inf output feedback on the three-link biped
CASES = [
    ("rabbit", t, v)
    for t in ("hinf_output_feedback", "hinf_state_feedback", "pd_luenberger", "hzd")
    for v in ("paper", "robust")
]
CASES += [("three_link", "hinf_output_feedback", "robust")]

TORQUE_TOL = 1e-9  # N m
STATE_TOL = 1e-12  # relative


@pytest.mark.parametrize("robot, controller, variant", CASES, ids=["-".join(c) for c in CASES])
def test_replay_gives_the_simulators_torques(cases, robot, controller, variant):
    case = cases.get(robot, controller, variant)
    res = case.result
    assert res.completed and res.steps == 3, res.fall_reason
    assert case.library.selftest() == 0
    rep = replay(case.library, res)
    assert rep.n_samples == int(np.isfinite(res.measurement).all(axis=1).sum()) > 1000
    assert rep.n_impacts == 2  # the third impact ends the run
    assert rep.accepted, rep.statuses
    assert rep.torque_error <= TORQUE_TOL
    assert rep.state_error <= STATE_TOL
    # the output is the simulator's torque within the motor limit, and saturated exactly where it is beyond it
    assert rep.output_error <= TORQUE_TOL
    assert rep.saturated == rep.expected_saturated


def test_the_paper_designs_exceed_the_motor_limit_somewhere(cases):
    """So the saturation branch of the replay is exercised (the robust designs limit inside the sample)."""
    saturated = {c: replay(cases.get(*c).library, cases.get(*c).result).saturated for c in CASES if c[0] == "rabbit"}
    assert any(n > 0 for (r, t, v), n in saturated.items() if v == "paper")
    assert all(n == 0 for (r, t, v), n in saturated.items() if v == "robust")


def test_the_default_ranges_accept_a_walk_down_an_18_degree_step(robust_of):
    """The accepted measurement and phase are wide enough for the hardest walk the robust design survives."""
    from hinfwalk.experiments.runner import run_scenario
    from hinfwalk.experiments.schema import scenario_from_dict

    sc = scenario_from_dict(
        {
            **robust_of.scenario.model_dump(),
            "name": "export_slope",
            "disturbances": {},
            "initial": {"deviation": 0.0},
            "terrain": {"slopes_deg": [-18.0]},
        }
    )
    run = run_scenario(sc, robust_of.designs, options=scenario_options(sc, compile=False))
    assert run.result.completed
    theta = run.result.q @ robust_of.designs.gait.model.phase_row
    assert theta.min() < robust_of.designs.gait.theta_minus - 0.25  # the step goes far beyond theta-
    rep = replay(robust_of.library, run.result)
    assert rep.statuses == {"OK": rep.n_samples}
    assert rep.torque_error <= TORQUE_TOL


def test_a_late_impact_flag_is_seen(robust_of):
    """The comparison can fail: the impact flag one sample late gives torques far off."""
    res = robust_of.result
    rows, flags = sample_rows(res)
    step = np.asarray(res.step).copy()
    for k in np.flatnonzero(flags):
        step[rows[k]] -= 1  # the first sample of the step counted in the previous one
    late = dataclasses.replace(res, step=step)
    rep = replay(robust_of.library, late)
    assert rep.n_impacts == 2
    assert rep.torque_error > 1e-3


def test_the_c_library_walks_the_robot_as_the_controller_does(robust_of):
    """The simulator driven by the exported library (ctypes, every sample) walks the same steps to the same end
    state.
    """
    sc, designs = robust_of.scenario, robust_of.designs
    ctrl, sensor, dist, terrain, q0, dq0 = build(sc, designs)
    opts = scenario_options(sc, compile=False)

    def walk(controller):
        sim = Simulator(
            plant_model(sc, designs.gait),
            controller,
            sample_time=sc.sample_time,
            sensor=sensor,
            disturbance=dist,
            terrain=terrain,
            options=opts,
        )
        return sim.run(q0, dq0, steps=sc.steps, seed=sc.seed)

    ours = LibraryController(robust_of.library)
    a, b = walk(ctrl), walk(ours)
    assert (a.status, a.steps) == (b.status, b.steps) == ("completed", sc.steps)
    assert set(ours.statuses) == {"OK"} and ours.statuses["OK"] == len(b.t) - 1
    assert len(a.t) == len(b.t)
    np.testing.assert_allclose(b.impact_t, a.impact_t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.r_[b.q[-1], b.dq[-1]], np.r_[a.q[-1], a.dq[-1]], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.controller_state[-1], a.controller_state[-1], rtol=0, atol=1e-9)
    assert b.end_time == pytest.approx(a.end_time, abs=1e-9)


@pytest.mark.parametrize("controller", ["hzd", "hinf_output_feedback"])
def test_init_from_the_first_measurement_is_the_controllers_initial_state(cases, controller):
    """hzd (robust): its blend starts from y0 (computed in C); the observer's: a constant estimate."""
    case = cases.get("rabbit", controller, "robust")
    ctrl, *_ = build(case.scenario, case.designs)
    m = case.library.manifest
    assert m["initial_state"] == ("casadi_jump(z, y0)" if controller == "hzd" else "constant")
    rng = np.random.default_rng(3)
    y_nom = np.array(case.result.measurement[0])
    for _ in range(5):
        y0 = y_nom + 0.01 * rng.standard_normal(len(y_nom))
        inst = case.library.instance()
        assert inst.init(0.0, y0) == 0
        want = np.asarray(ctrl.initial_state(0.0, y0), dtype=float)
        np.testing.assert_allclose(inst.state(), want, rtol=1e-12, atol=1e-12)


def test_a_library_refuses_another_robot_and_another_sample_time(cases):
    from hinfwalk.model import load

    case = cases.get("rabbit", "hzd", "paper")
    lc = LibraryController(case.library)
    with pytest.raises(ValueError, match="exported for robot 'rabbit'"):
        lc.bind(load("three_link"))
    y0 = case.result.measurement[0]
    lc.initial_state(0.0, y0)
    with pytest.raises(ValueError, match="sample time"):
        lc.update(0.0, 2e-3, y0, False, np.zeros(0))
