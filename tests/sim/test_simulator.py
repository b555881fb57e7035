"""The hybrid simulator: accuracy, events, zero-order hold, falls, errors."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from hinfwalk.control import ConstantTorque, Controller, JointPD, ZeroTorque
from hinfwalk.model import BipedParameters
from hinfwalk.sim import SimOptions, SimResult, Simulator, integrate_swing, simulate

UPRIGHT = np.array([np.pi / 2, 0, 0, 0, 0])


def near_strike_state(model, height=0.01):
    """Stance leg leaning forward, swing foot ahead and ``height`` above the ground, moving down."""
    from scipy.optimize import brentq

    q1, q2, q3, q5 = np.pi / 2 - 0.3, 0.1, 0.0, 0.2
    q4 = brentq(lambda a: model.swing_foot_height(np.array([q1, q2, q3, a, q5])) - height, -1.2, -0.52)
    q = np.array([q1, q2, q3, q4, q5])
    assert model.points(q)["swing_foot"][0] > 0.1
    dq = np.array([-0.8, 0.0, 0.0, -0.3, 0.0])
    assert model.point_velocities(q, dq)["swing_foot"][1] < 0
    return q, dq


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_passive_swing_conserves_energy(model, seed):
    rng = np.random.default_rng(seed)
    q0 = UPRIGHT + rng.uniform(-0.6, 0.6, 5)
    dq0 = rng.uniform(-2, 2, 5)
    t, x = integrate_swing(model, q0, dq0, 0.5)
    E = model.energy(x[:, :5], x[:, 5:])
    scale = abs(E[0]) + model.kinetic_energy(q0, dq0) + 1.0
    assert np.abs(E - E[0]).max() / scale < 1e-8


def test_integration_matches_scipy(model):
    q0, dq0 = UPRIGHT + np.array([0.1, 0.2, -0.1, 0.3, 0.2]), np.array([-1.0, 0.5, 0.0, 0.2, -0.3])
    t, x = integrate_swing(model, q0, dq0, 0.3)

    def f(_, s):
        return np.concatenate([s[5:], model.forward_dynamics(s[:5], s[5:])])

    ref = solve_ivp(f, (0, 0.3), np.concatenate([q0, dq0]), method="DOP853", rtol=1e-13, atol=1e-13, t_eval=t)
    assert np.abs(ref.y.T - x).max() < 1e-8


def test_impact_time_located_to_1e_9(model):
    q0, dq0 = near_strike_state(model)
    res = simulate(model, ZeroTorque(), q0, dq0, steps=1, t_max=0.5)
    assert res.steps == 1, res.fall_reason

    def f(_, s):
        return np.concatenate([s[5:], model.forward_dynamics(s[:5], s[5:])])

    def hit(_, s):
        return model.swing_foot_height(s[:5])

    hit.terminal, hit.direction = True, -1
    ref = solve_ivp(f, (0, 0.5), np.concatenate([q0, dq0]), method="DOP853", rtol=1e-13, atol=1e-13, events=hit)
    t_ref = ref.t_events[0][0]
    assert abs(res.impact_t[0] - t_ref) < 1e-9
    # the pre-impact state is on the guard and the post-impact state is relabeled
    assert abs(model.swing_foot_height(res.impact_q_minus[0])) < 1e-10
    assert np.allclose(res.impact_q_plus[0], model.relabel @ res.impact_q_minus[0])


def test_fall_is_reported_not_raised(model):
    res = simulate(
        model, ZeroTorque(), UPRIGHT + np.array([-0.05, 0.1, 0.1, 0.0, 0.1]), np.zeros(5), steps=3, t_max=3.0
    )
    assert res.status == "fall"
    assert not res.completed
    assert isinstance(res.fall_reason, str) and "t =" in res.fall_reason
    assert res.end_time < 3.0


class RecordingController(Controller):
    """A Python controller whose torque is a function of time only; records its calls."""

    name = "recording"

    def __init__(self):
        self.calls = []

    def update(self, t, h, y, impact, z):
        self.calls.append((t, bool(impact)))
        return np.array([np.sin(40 * t), 0.0, 0.0, 0.0]), z


def test_zero_order_hold_changes_torque_only_at_samples(model):
    ctrl = RecordingController()
    h = 0.004
    res = simulate(model, ctrl, *near_strike_state(model, 0.03), steps=1, t_max=0.2, sample_time=h)
    times = np.array([c[0] for c in ctrl.calls])
    assert np.allclose(times, h * np.arange(len(times)), atol=1e-12)
    # between samples the torque is what the controller returned at the sample
    assert np.allclose(
        res.torque[: len(times), 0][res.step[: len(times)] == 0], np.sin(40 * times)[res.step[: len(times)] == 0]
    )
    # the plant sees piecewise-constant torque: compare with scipy over the first samples
    k = 10
    s = np.concatenate([res.q[0], res.dq[0]])
    for i in range(k):
        tau = np.array([np.sin(40 * i * h), 0, 0, 0])
        sol = solve_ivp(
            lambda _, x: np.concatenate([x[5:], model.forward_dynamics(x[:5], x[5:], tau)]),  # noqa: B023 (this solve only)
            (i * h, (i + 1) * h),
            s,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        s = sol.y[:, -1]
    assert np.allclose(s, np.concatenate([res.q[k], res.dq[k]]), atol=1e-9)


def test_controller_learns_of_impact_at_next_sample(model):
    ctrl = RecordingController()
    h = 0.002
    res = simulate(model, ctrl, *near_strike_state(model, 0.01), steps=2, t_max=0.5, sample_time=h)
    assert res.steps >= 1
    t_imp = res.impact_t[0]
    flagged = [t for t, f in ctrl.calls if f]
    assert flagged, "the contact flag was never raised"
    assert t_imp < flagged[0] <= t_imp + h + 1e-12
    assert sum(1 for t, f in ctrl.calls if f and t < flagged[0] + h / 2) == 1


def test_compiled_and_python_paths_agree(model):
    """A CasADi controller run through the compiled chunks and the same law in Python."""

    class PythonPD(Controller):
        name = "python_pd"

        def update(self, t, h, y, impact, z):
            return 300 * (0.0 - y[1:5]) - 30 * y[6:10], z

    q0 = UPRIGHT + np.array([-0.02, 0.05, 0.02, -0.03, 0.04])
    a = simulate(model, JointPD(np.zeros(4), 300, 30), q0, np.zeros(5), steps=1, t_max=0.3)
    b = simulate(model, PythonPD(), q0, np.zeros(5), steps=1, t_max=0.3)
    assert a.meta["compiled_chunks"] and not b.meta["compiled_chunks"]
    assert len(a.t) == len(b.t)
    assert np.abs(a.q - b.q).max() < 1e-12
    assert np.abs(a.torque - b.torque).max() < 1e-9


def test_vm_and_compiled_chunks_agree(model):
    q0 = UPRIGHT + np.array([-0.02, 0.05, 0.02, -0.03, 0.04])
    a = simulate(model, JointPD(np.zeros(4), 300, 30), q0, np.zeros(5), steps=1, t_max=0.3)
    b = simulate(
        model, JointPD(np.zeros(4), 300, 30), q0, np.zeros(5), steps=1, t_max=0.3, options=SimOptions(compile=False)
    )
    assert np.abs(a.q - b.q).max() < 1e-12


def test_result_save_load_roundtrip(model, tmp_path):
    res = simulate(model, ZeroTorque(), *near_strike_state(model), steps=1, t_max=0.3)
    res.save(tmp_path / "run")
    back = SimResult.load(tmp_path / "run")
    assert back == res
    assert back.meta["sample_time"] == res.meta["sample_time"]
    assert (tmp_path / "run.npz").exists() and (tmp_path / "run.json").exists()


def test_bad_inputs_are_named(model):
    with pytest.raises(ValueError, match="q0"):
        simulate(model, ZeroTorque(), np.zeros(4), np.zeros(5))
    with pytest.raises(ValueError, match="dq0"):
        simulate(model, ZeroTorque(), UPRIGHT, np.array([0, 0, np.nan, 0, 0]))
    with pytest.raises(ValueError, match="sample_time"):
        simulate(model, ZeroTorque(), UPRIGHT, np.zeros(5), sample_time=-1e-3)
    with pytest.raises(ValueError, match="steps"):
        simulate(model, ZeroTorque(), UPRIGHT, np.zeros(5), steps=-1)
    with pytest.raises(ValueError, match="options.chunk"):
        SimOptions(chunk=0)
    with pytest.raises(ValueError, match="torso_mass"):
        BipedParameters(torso_mass=-1.0)
    with pytest.raises(ValueError, match="femur_com"):
        BipedParameters(femur_com=0.5)
    with pytest.raises(ValueError, match="q"):
        model.D(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        model.H(np.zeros(5), np.array([np.inf, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="torque"):
        ConstantTorque([1.0, 2.0], model=model).casadi_update()


def test_simulator_rejects_sensor_controller_mismatch(model):
    from hinfwalk.sim import JointSensor

    with pytest.raises(ValueError, match="expects"):
        Simulator(model, ZeroTorque(), sensor=JointSensor(velocities=False))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scuffing=st.sampled_from(["fall", "ignored"]),
    pinned=st.booleans(),
    extra=st.floats(0.0, 0.3),
)
def test_exact_tests_at_flagged_samples_find_what_testing_every_sample_finds(model, seed, scuffing, pinned, extra):
    """The first special sample and the section crossings before it, found by testing only the samples the
    compiled sample flagged, are those of the exact tests applied to every sample (an independent reference;
    with pinned contact a pulling or slipping stance foot is not special)."""
    sim = _event_sim(model)
    sim.scuffing, sim.pinned = scuffing, pinned
    lay, B, N = sim.layout, 3, 16
    rng = np.random.default_rng(seed)
    outs = np.zeros((lay.n_out, B, N))
    q0 = lay.out_quant.start
    # values near each test's threshold, so that every test fires now and then
    outs[lay.out_err] = rng.uniform(0.0, 1.05, (B, N))
    outs[q0 + 0] = rng.uniform(-0.01, 0.2, (B, N))  # swing-foot clearance
    outs[q0 + 1] = rng.uniform(-0.1, 0.3, (B, N))  # swing-foot x
    outs[q0 + 2] = rng.uniform(sim.hip_min - 0.01, sim.hip_min + 0.3, (B, N))
    for k in range(len(sim.fall_points)):
        outs[q0 + 3 + k] = rng.uniform(-0.01, 0.5, (B, N))
    theta = np.cumsum(rng.uniform(-0.05, 0.01, (B, N + 1)), axis=1) + sim.options.section + 0.1
    theta0, outs[q0 + lay.THETA] = theta[:, 0], theta[:, 1:]
    outs[lay.out_grf.start + 1] = rng.uniform(-5.0, 200.0, (B, N))
    outs[lay.out_grf.start] = rng.uniform(-130.0, 130.0, (B, N))
    clearance0 = rng.uniform(-0.01, 0.1, B)
    n_time = rng.integers(0, N + 1, B)

    class Run:
        pass

    section = sim.options.section
    for i in range(B):
        r = Run()
        r.clearance = clearance0[i]
        # the reference: every test at every sample
        clear, special = outs[q0, i], np.zeros(N, dtype=bool)
        for j in range(N):
            clear_start = clearance0[i] if j == 0 else clear[j - 1]
            strike = clear[j] < 0 and (
                scuffing == "fall" or (clear_start >= 0 and outs[q0 + 1, i, j] > sim.strike_min_x)
            )
            grf = outs[lay.out_grf, i, j]
            special[j] = (
                outs[lay.out_err, i, j] > 1.0
                or strike
                or outs[q0 + 2, i, j] < sim.hip_min
                or any(outs[q0 + 3 + k, i, j] < 0 for k in range(len(sim.fall_points)))
                or (not pinned and (grf[1] <= 0 or abs(grf[0]) > sim.mu * grf[1]))
                or j >= n_time[i]
            )
        first = int(np.argmax(special)) if special.any() else N
        starts = np.concatenate([[theta0[i]], outs[q0 + lay.THETA, i, :-1]])
        crossings = [j for j in range(first) if starts[j] > section >= outs[q0 + lay.THETA, i, j]]
        # the compiled sample's flag: a superset of the tests (plus samples flagged for nothing)
        flagged = special.copy()
        flagged[: n_time[i]] = special[: n_time[i]] | (rng.uniform(size=n_time[i]) < extra)
        flagged |= (starts > section - 1e-9) & (outs[q0 + lay.THETA, i] <= section + 1e-9)
        flagged &= np.arange(N) < n_time[i]  # (past the time limit: the time test, done for every sample)
        got = sim._first_special(r, i, flagged, int(n_time[i]), theta0, outs)
        assert got == (first, crossings)


_EVENT_SIM = {}


def _event_sim(model):
    """A simulator of RABBIT with a Poincare section (its layout and event tests; built once, never run)."""
    if "sim" not in _EVENT_SIM:
        _EVENT_SIM["sim"] = Simulator(model, ZeroTorque(), options=SimOptions(compile=False))
    return _EVENT_SIM["sim"]


@pytest.fixture(scope="module")
def locating_sims(model):
    """Compiled simulators of the unactuated RABBIT: the default event tolerance and a tolerance so tight that
    the Newton iteration often needs more evaluations than the compiled locator has."""
    return [Simulator(model, ZeroTorque()), Simulator(model, ZeroTorque(), options=SimOptions(event_tol=1e-16))]


@settings(max_examples=30, deadline=None)
@given(
    u=st.floats(0.02, 1.3),
    scale=st.floats(0.6, 1.6),
    which=st.sampled_from(["clearance", "theta"]),
    tight=st.booleans(),
)
def test_compiled_locator_is_the_python_loop_bit_for_bit(model, locating_sims, u, scale, which, tight):
    """Where the compiled locator answers (ok), its crossing time and state are bitwise those of the Python loop;
    it answers exactly when the Python loop needed at most LOCATE_EVALUATIONS evaluations after the first."""
    from hinfwalk.sim import simulator as S

    sim = locating_sims[int(tight)]
    q, dq = near_strike_state(model, 0.005)
    dq = scale * dq
    X = np.concatenate([q, dq])
    tau, alpha, p, h = np.zeros(sim.n_u), np.zeros(2), np.zeros(sim.n_p), sim.h
    rates = sim._rates(X, alpha)
    index = S._Layout.CLEARANCE if which == "clearance" else sim.layout.THETA
    value = sim._quantities(0.0, X, tau, alpha, p)[index]
    level = value + u * h * rates[0 if which == "clearance" else 1]  # crossed at about u h (u > 1: not crossed)
    locator = sim._locators[index]
    t_c, X_c, ok = locator(0.0, X, tau, h, alpha, level, p)
    substeps = []  # of each flow the Python loop integrates (more than one: a refined flow)
    original, saved = sim._flow, sim._locators

    def counting(*args):
        out = original(*args)
        substeps.append(out[1])
        return out

    sim._locators, sim._flow = {}, counting
    try:
        t_py, X_py = sim._locate(0.0, X, tau, h, alpha, index, level, p)
    finally:
        sim._locators, sim._flow = saved, original
    assert bool(ok) == (len(substeps) - 1 <= S.LOCATE_EVALUATIONS and set(substeps) == {1})
    if ok:
        assert t_c == t_py and np.array_equal(X_c, X_py)


@settings(max_examples=15, deadline=None)
@given(
    n_sub=st.sampled_from([3, 5, 16]),
    seed=st.integers(0, 2**32 - 1),
    h=st.floats(1e-5, 2e-3),
    push=st.booleans(),
)
def test_a_refined_flow_is_the_inlined_substeps_bit_for_bit(model, n_sub, seed, h, push):
    """The refinement's flow (an MX function calling one substep n times, built in milliseconds) gives bitwise
    the numbers of the same substeps inlined into one SX graph (the chunk's construction)."""
    sim = _event_sim(model)
    inlined = _EVENT_SIM.setdefault(("inlined", n_sub), sim._plant_function(n_sub))
    called = _EVENT_SIM.setdefault(("called", n_sub), sim._plant_function(n_sub, inline=False))
    assert called.is_a("MXFunction") and inlined.is_a("SXFunction")
    rng = np.random.default_rng(seed)
    q, dq = near_strike_state(model, 0.05)
    X = np.concatenate([q, 2.0 * dq]) + rng.normal(scale=0.05, size=sim.n_X)
    tau, t = rng.normal(scale=30.0, size=sim.n_u), rng.uniform(0.0, 3.0)
    p = rng.normal(scale=20.0, size=sim.n_p) if push else np.zeros(sim.n_p)
    for a, b in zip(inlined(t, X, tau, h, p), called(t, X, tau, h, p)):
        assert np.array_equal(np.asarray(a), np.asarray(b))


# -- quiet chunks in C (hinfwalk.sim._quiet_chunks) -----------------------------------------------------------


def _in_c_and_in_python(ctrl, **kw):
    import hinfwalk as hw

    in_c, in_python = hw.simulator(ctrl, **kw), hw.simulator(ctrl, **kw)
    in_python._c_chunks = (in_python._chunk, None)  # this one keeps the Python loop
    return in_c, in_python


@pytest.mark.parametrize(
    "robot, controller, variant, deviation, sim_kw, run_kw",
    [
        ("rabbit", "hzd", "paper", 0.05, {}, {}),
        ("rabbit", "hinf_output_feedback", "robust", 0.05, {}, {"terrain": "slopes"}),
        ("rabbit", "hinf_output_feedback", "robust", 0.03, {"sensor": "noisy"}, {"seed": 7}),
        ("rabbit", "pd_luenberger", "robust", 0.05, {"disturbance": "push"}, {"disturbance": "push"}),
        ("rabbit", "hinf_state_feedback", "paper", 0.05, {}, {"t_max": 1.2345}),
        ("rabbit", "hzd", "paper", 0.05, {}, {"stop_after_sections": 3}),
        ("rabbit", "hzd", "robust", 0.2, {}, {}),  # a fall (the stance foot slips after 91 samples)
        ("three_link", "hzd", "paper", 0.03, {}, {}),  # scuffing "ignored"
    ],
)
def test_quiet_chunks_in_c_are_the_python_loop_bit_for_bit(
    robot, controller, variant, deviation, sim_kw, run_kw, run_difference
):
    """The chunks run in C one after the other are the Python loop's chunk calls: the same run, bit for bit
    (slopes, sensor noise drawn ahead and rewound, a per-run force, the time limit, sections, a fall)."""
    import hinfwalk as hw
    from hinfwalk.sim import HipForce, JointSensor, SlopeSequence

    gait = hw.load_gait(robot)
    ctrl = hw.controller(gait, controller, variant=variant)
    sim_kw = {
        **({"sensor": JointSensor(velocities=False, position_noise=2e-3)} if sim_kw.get("sensor") else {}),
        **({"disturbance": HipForce(force=(5.0, 0.0))} if sim_kw.get("disturbance") else {}),
    }
    if run_kw.get("terrain"):
        run_kw = {**run_kw, "terrain": SlopeSequence([3.0, -4.0, 2.0])}
    if run_kw.get("disturbance"):
        run_kw = {**run_kw, "disturbance": HipForce(force=(8.0, 0.0))}  # another magnitude for this run
    in_c, in_python = _in_c_and_in_python(ctrl, **sim_kw)
    q0, dq0 = gait.deviated_initial_state(deviation)
    a = in_c.run(q0, dq0, steps=5, **run_kw)
    assert in_c._quiet_chunks() is not None
    b = in_python.run(q0, dq0, steps=5, **run_kw)
    assert in_python._quiet_chunks() is None
    assert run_difference(a, b) == []
    assert len(a.t) > 80


def test_most_chunks_of_a_walk_run_in_c():
    """A 5-step walk: the C loop computes the chunks, Python only the one of each event."""
    import hinfwalk as hw

    gait = hw.load_gait("rabbit")
    sim = hw.simulator(hw.controller(gait, "hzd", variant="paper"))
    quiet = sim._quiet_chunks()
    assert quiet is not None
    calls, chunks = [], []
    run = quiet.run

    def counted(*args):
        out = run(*args)
        calls.append(1)
        chunks.append(out[0])
        return out

    quiet.run = counted
    accepted = []
    accept = sim._accept
    sim._accept = lambda *a: (accepted.append(1), accept(*a))
    res = sim.run(*gait.initial_state(), steps=5)
    assert res.status == "completed"
    # about 9 chunks a step, 2 of them (impact, section crossing) handed to Python
    assert sum(chunks) > 40 and len(accepted) <= 2 * 5 + 2 and len(calls) <= len(accepted) + 1


def test_the_c_loops_take_only_functions_of_the_sizes_of_their_buffers():
    import casadi as ca

    from hinfwalk.sim._c_calls import has_sizes

    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2, 2)
    f = ca.Function("f", [x, y], [ca.vertcat(x, 1), y @ y, ca.sum1(x)])
    assert has_sizes(f, (3, 4), (4, 4)) and has_sizes(f, (3, 4), (4, 4, 1))
    assert not has_sizes(f, (3, 4), (3, 4))  # an output of another size
    assert not has_sizes(f, (3,), (4,)) and not has_sizes(f, (3, 4), (4, 4, 1, 1))
    sparse = ca.Function("g", [x], [ca.SX(ca.Sparsity.diag(3))])
    assert not has_sizes(sparse, (3,), (9,))  # the C loops write dense buffers
