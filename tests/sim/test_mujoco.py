"""MuJoCo as an independent engine: the MJCF against the model, the state map, settings, a short walk."""

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hinfwalk.control import ZeroTorque
from hinfwalk.control.hzd import HZDController
from hinfwalk.gait import load
from hinfwalk.model import list_robots, rabbit
from hinfwalk.model import load as load_robot
from hinfwalk.model.description import load_description
from hinfwalk.sim import HipForce, JointFriction, SimResult, Simulator, SlopeSequence
from hinfwalk.sim.metrics import run_metrics
from hinfwalk.sim.mujoco import (
    JOINT_NAMES,
    ContactSettings,
    MuJoCoOptions,
    MuJoCoSimulator,
    build_model,
    make_mjcf,
    project_from_qpos,
    qpos_from_project,
    qpos_jacobian,
)

RABBIT_FRICTION = load_description("rabbit").disturbances.joint_friction  # (88)


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


def _random_state(rng):
    q = np.array([math.pi / 2, 0, 0, 0, 0]) + rng.uniform(-1.2, 1.2, 5)
    return q, rng.uniform(-4, 4, 5), rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)


@pytest.mark.parametrize("rotor", [True, False])
def test_mass_matrix_and_potential_equal_the_model(rotor):
    """T^T M_mujoco T = D_e and MuJoCo's potential = V(q) + m g y_st, to 1e-8, both stance legs."""
    m = rabbit(rotor_inertia=rotor)
    _, mm = build_model(m.params)
    mm.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d = mujoco.MjData(mm)
    M = np.zeros((mm.nv, mm.nv))
    rng = np.random.default_rng(3)
    worst_M = worst_V = 0.0
    for _ in range(40):
        q, dq, foot, foot_v = _random_state(rng)
        for stance in (0, 1):
            d.qpos[:], d.qvel[:] = qpos_from_project(m.params, q, dq, stance, foot, foot_v)
            mujoco.mj_forward(mm, d)
            mujoco.mj_fullM(mm, d, M)
            T = qpos_jacobian(m.params, q, stance)
            worst_M = max(worst_M, np.abs(T.T @ M @ T - m.extended_inertia(q)).max())
            V = m.potential_energy(q) + m.params.total_mass * m.params.gravity * foot[1]
            worst_V = max(worst_V, abs(d.energy[0] - V))
    assert worst_M < 1e-8
    assert worst_V < 1e-8


@pytest.mark.parametrize("name", list_robots())
def test_every_robot_mass_matrix_and_potential_equal_the_model(name):
    """The MJCF generated from each shipped description: T^T M T = D_e and MuJoCo's potential = V + m g y_st,
    both stance legs.
    """
    m = load_robot(name)
    _, mm = build_model(m)
    assert mm.nv == m.n + 2 and mm.nu == m.n_u
    mm.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d = mujoco.MjData(mm)
    M = np.zeros((mm.nv, mm.nv))
    rng = np.random.default_rng(4)
    worst_M = worst_V = worst_x = 0.0
    for _ in range(30):
        q = np.r_[math.pi / 2, np.zeros(m.n - 1)] + rng.uniform(-1.2, 1.2, m.n)
        dq, foot, foot_v = rng.uniform(-4, 4, m.n), rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)
        for stance in (0, 1):
            d.qpos[:], d.qvel[:] = qpos_from_project(m, q, dq, stance, foot, foot_v)
            mujoco.mj_forward(mm, d)
            mujoco.mj_fullM(mm, d, M)
            T = qpos_jacobian(m, q, stance)
            worst_M = max(worst_M, np.abs(T.T @ M @ T - m.extended_inertia(q)).max())
            worst_V = max(worst_V, abs(d.energy[0] - (m.potential_energy(q) + m.total_mass * m.gravity * foot[1])))
            q2, dq2, f2, fv2 = project_from_qpos(m, d.qpos, d.qvel, stance)
            worst_x = max(
                worst_x,
                np.abs(q2 - q).max(),
                np.abs(dq2 - dq).max(),
                np.abs(f2 - foot).max(),
                np.abs(fv2 - foot_v).max(),
            )
            # the feet where the model puts them
            pts = m.points(q)
            assert np.allclose(d.geom_xpos[mm.geom(f"foot{stance}").id][[0, 2]], foot, atol=1e-12)
            assert np.allclose(
                d.geom_xpos[mm.geom(f"foot{1 - stance}").id][[0, 2]], foot + pts["swing_foot"], atol=1e-12
            )
    assert worst_M < 1e-8 and worst_V < 1e-8 and worst_x < 1e-12


def test_three_link_scuffing_is_not_a_link_contact():
    """Straight legs (scuffing "ignored"): the legs' capsules do not collide with the ground, the torso still does."""
    m = load_robot("three_link")
    _, mm = build_model(m)
    assert tuple(mm.joint(i).name for i in range(mm.njnt)) == ("rootx", "rootz", "rooty", "hip0", "hip1")
    assert mm.geom("leg0").contype == 0 and mm.geom("leg1").contype == 0 and mm.geom("torso").contype == 2
    assert np.allclose(mm.dof_armature, 0.0)


def test_mjcf_structure(model):
    xml, mm = build_model(model.params)
    assert xml == make_mjcf(model.params)
    assert tuple(mm.joint(i).name for i in range(mm.njnt)) == JOINT_NAMES
    assert mm.nv == 7 and mm.nu == 4
    arm = model.params.reflected_rotor_inertia
    assert np.allclose(mm.dof_armature, [0, 0, 0, arm, arm, arm, arm])
    assert not mm.actuator_ctrllimited.any()  # no limit unless asked
    _, limited = build_model(model.params, torque_limit=150.0)
    assert limited.actuator_ctrllimited.all() and np.allclose(limited.actuator_ctrlrange, [[-150, 150]] * 4)
    assert mm.opt.timestep == ContactSettings().timestep


def test_state_map_round_trip_and_jacobian(model):
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, dq, foot, foot_v = _random_state(rng)
        for stance in (0, 1):
            qpos, qvel = qpos_from_project(model.params, q, dq, stance, foot, foot_v)
            q2, dq2, f2, fv2 = project_from_qpos(model.params, qpos, qvel, stance)
            assert np.allclose(q2, q, atol=1e-12) and np.allclose(dq2, dq, atol=1e-12)
            assert np.allclose(f2, foot, atol=1e-12) and np.allclose(fv2, foot_v, atol=1e-12)
            # T = d qpos / d q_e against central differences of the exact map
            T = qpos_jacobian(model.params, q, stance)
            qe = np.concatenate([q, foot])
            eps = 1e-6
            fd = np.zeros((7, 7))
            for i in range(7):
                a, b = qe.copy(), qe.copy()
                a[i] += eps
                b[i] -= eps
                pa = qpos_from_project(model.params, a[:5], dq, stance, a[5:])[0]
                pb = qpos_from_project(model.params, b[:5], dq, stance, b[5:])[0]
                fd[:, i] = (pa - pb) / (2 * eps)
            assert np.abs(fd - T).max() < 1e-8


def test_feet_and_knees_where_the_model_puts_them(model):
    _, mm = build_model(model.params)
    d = mujoco.MjData(mm)
    rng = np.random.default_rng(7)
    q, dq, foot, _ = _random_state(rng)
    for stance in (0, 1):
        d.qpos[:], _ = qpos_from_project(model.params, q, dq, stance, foot)
        mujoco.mj_kinematics(mm, d)
        pts = model.points(q)
        sw, st = f"foot{1 - stance}", f"foot{stance}"
        assert np.allclose(d.geom_xpos[mm.geom(st).id][[0, 2]], foot, atol=1e-12)
        assert np.allclose(d.geom_xpos[mm.geom(sw).id][[0, 2]], foot + pts["swing_foot"], atol=1e-12)
        assert np.allclose(d.xpos[mm.body(f"tibia{stance}").id][[0, 2]], foot + pts["stance_knee"], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"timeconst": -1.0}, "contact.timeconst"),
        ({"timeconst": 1e-4}, "contact.timeconst"),  # below 2 * timestep
        ({"timestep": 1e-3}, "contact.timestep"),
        ({"dampratio": 0.0}, "contact.dampratio"),
        ({"friction": float("nan")}, "contact.friction"),
        ({"foot_radius": 0.1}, "contact.foot_radius"),
        ({"impratio": 0.5}, "contact.impratio"),
        ({"cone": "round"}, "contact.cone"),
        ({"integrator": "leapfrog"}, "contact.integrator"),
        ({"solimp": (0.9, 0.95)}, "contact.solimp"),
        ({"noslip_iterations": 1.5}, "contact.noslip_iterations"),
    ],
)
def test_bad_contact_settings_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        ContactSettings(**kwargs)


def test_bad_options_and_sample_time(model):
    with pytest.raises(ValueError, match=r"options\.max_slip"):
        MuJoCoOptions(max_slip=0.0)
    with pytest.raises(ValueError, match=r"options\.off_time"):
        MuJoCoOptions(off_time=1.0)
    with pytest.raises(ValueError, match="integer multiple of contact.timestep"):
        MuJoCoSimulator(model, ZeroTorque(), sample_time=1.1e-3)
    with pytest.raises(ValueError, match="stance must be 0 or 1"):
        qpos_from_project(model.params, np.zeros(5), np.zeros(5), 2)


def test_hip_force_maps_onto_the_root_slides(gait):
    """A force at the hip is J_hip^T f: exactly (f_x, f_y) on MuJoCo's root slides, nothing on the joints."""
    sim = MuJoCoSimulator(gait.model, ZeroTorque(), disturbance=HipForce(force=(5.0, -2.0)))
    q, dq = gait.initial_state()
    sim._apply_force(0.1, q, dq, 1)
    assert np.allclose(sim.data.qfrc_applied, [5.0, -2.0, 0, 0, 0, 0, 0], atol=1e-12)
    assert not sim._force_per_step
    fr = MuJoCoSimulator(gait.model, ZeroTorque(), disturbance=JointFriction(RABBIT_FRICTION))
    assert fr._force_per_step
    fr._apply_force(0.0, q, dq, 0)
    w = JointFriction(RABBIT_FRICTION).torque(
        dq
    )  # generalized force on q2..q5; MuJoCo's hinges are -q, so the same with a minus sign
    assert np.allclose(fr.data.qfrc_applied[[4, 3, 5, 6]], -w[1:], atol=1e-12)


def test_short_walk_matches_the_rigid_simulator(gait):
    """HZD from the orbit: 3 steps on MuJoCo, a SimResult like the rigid one, period and step length within 1 %."""
    ctrl = HZDController(gait.model, gait)
    q0, dq0 = gait.initial_state()
    res = MuJoCoSimulator(gait.model, ctrl).run(q0, dq0, steps=3)
    rig = Simulator(gait.model, ctrl).run(q0, dq0, steps=3)
    assert isinstance(res, SimResult)
    assert res.status == "completed" and res.steps == 3, res.fall_reason
    assert res.meta["engine"] == "mujoco" and res.meta["airborne_ms"] < 5.0
    assert res.meta["stance_slip_mm"] < 1.0
    n = len(res.t)
    assert res.q.shape == (n, 5) and res.torque.shape == (n, 4) and res.grf.shape == (n, 2)
    assert np.all(np.diff(res.t) > 0)
    # stance relabeling: after each touchdown q is in the new labels (theta back near theta+)
    for k in range(1, 3):
        first = np.flatnonzero(res.step == k)[0]
        assert abs(res.theta[first] - gait.theta_plus) < 0.02
    assert np.all(res.grf[np.isfinite(res.grf[:, 1]), 1] >= 0.0)
    T, Tr = np.diff(res.impact_t).mean(), np.diff(rig.impact_t).mean()
    L, Lr = res.step_lengths().mean(), rig.step_lengths().mean()
    assert abs(T / Tr - 1) < 0.01 and abs(L / Lr - 1) < 0.01
    # the impact: the rigid map applied to MuJoCo's touchdown state predicts MuJoCo's post-impact theta'
    imp = gait.model.impact(res.impact_q_minus[0], res.impact_dq_minus[0])
    dth = lambda dq: dq[0] + dq[1] / 2  # noqa: E731
    assert abs(dth(res.impact_dq_plus[0]) - dth(imp.dq)) < 0.05
    # Poincaré crossings like the rigid simulator's
    p, pr = res.section_x[:, 5] + res.section_x[:, 6] / 2, rig.section_x[:, 5] + rig.section_x[:, 6] / 2
    assert len(p) == len(pr) and np.abs(p - pr).max() < 0.02
    m = run_metrics(res, gait)
    assert m["steps"] == 3 and m["mean_step_length"] == pytest.approx(L)


def test_passive_robot_falls_with_a_reason(gait):
    q0, dq0 = gait.initial_state()
    res = MuJoCoSimulator(gait.model, ZeroTorque()).run(q0, dq0, steps=2, t_max=2.0)
    assert res.status == "fall"
    assert any(w in res.fall_reason for w in ("hip below", "touched the ground", "struck", "slipped"))


def test_slope_foothold_on_the_virtual_line(gait):
    """The swing foot of step 0 lands on the line of slope 5 degrees through the stance foot, on a level patch."""
    ctrl = HZDController(gait.model, gait)
    q0, dq0 = gait.initial_state()
    res = MuJoCoSimulator(gait.model, ctrl, terrain=SlopeSequence([5.0])).run(q0, dq0, steps=1)
    assert res.steps == 1, res.fall_reason
    foot = res.stance_foot[-1]
    assert foot[1] == pytest.approx(math.tan(math.radians(5.0)) * foot[0], abs=1e-9)
    # the swing foot really came down there (to within the soft contact's penetration)
    sw = gait.model.points(res.impact_q_minus[0])["swing_foot"]
    assert sw[0] == pytest.approx(foot[0], abs=5e-4)  # relative to the stance foot, which slid a little
    assert abs(sw[1] - foot[1]) < 5e-4
    assert res.impact_slope[0] == pytest.approx(math.radians(5.0))


def test_a_link_on_the_ground_is_detected(gait):
    """Contact sensors on the link capsules: the torso lying on the ground is seen, a standing robot is not."""
    sim = MuJoCoSimulator(gait.model, ZeroTorque())
    d = sim.data
    q0, dq0 = gait.initial_state()
    sim._foothold, sim._alpha = np.zeros(2), np.zeros(2)
    sim._place_segments()
    d.qpos[:], d.qvel[:] = qpos_from_project(gait.model.params, q0, dq0, 0)
    mujoco.mj_forward(sim.mj, d)
    assert sim._link_contact() is None
    d.qpos[:] = [0.0, 0.02, -math.pi / 2, 0.0, 0.0, 0.0, 0.0]  # hip at 2 cm, torso horizontal
    mujoco.mj_forward(sim.mj, d)
    assert sim._link_contact() == "torso"


@pytest.mark.parametrize("name", ["three_link", "five_link_2003"])
def test_other_robots_run_on_mujoco(name):
    """The same loop for n = 3 and another five-link robot: a passive collapse ends in a fall with a reason,
    sizes n and n_u.
    """
    m = load_robot(name)
    q0 = np.r_[math.pi / 2 + 0.2, np.zeros(m.n - 1)]
    res = MuJoCoSimulator(m, ZeroTorque(m)).run(q0, np.zeros(m.n), steps=2, t_max=1.5)
    assert res.status == "fall" and res.fall_reason
    assert res.q.shape[1] == m.n and res.torque.shape[1] == m.n_u and res.section_x.shape[1] == 2 * m.n


# -- quiet samples in C (hinfwalk.sim._mujoco_quiet) ----------------------------------------------------------


def _c_and_python(ctrl, model=None, **kw) -> tuple[MuJoCoSimulator, MuJoCoSimulator]:
    model = model if model is not None else ctrl.model
    in_c, in_python = MuJoCoSimulator(model, ctrl, **kw), MuJoCoSimulator(model, ctrl, **kw)
    in_python._quiet = None
    return in_c, in_python


def test_quiet_samples_run_in_c_when_a_compiler_is_there(gait):
    """With a C compiler the quiet samples have their C loop, and a walk leaves only its events to Python."""
    from hinfwalk import _casadi

    if _casadi._compiler() is None:
        pytest.skip("no C compiler: the engine runs its Python loop")
    sim = MuJoCoSimulator(gait.model, HZDController(gait.model, gait))
    assert sim._quiet is not None
    in_python = []
    sample = sim._sample
    sim._sample = lambda r: (in_python.append(r.t), sample(r))
    q0, dq0 = gait.initial_state()
    res = sim.run(q0, dq0, steps=3)
    assert res.status == "completed"
    # touchdowns, soft impacts and section crossings: about 25 samples a step of ~540
    assert 0 < len(in_python) < 0.05 * len(res.t)
    assert (
        MuJoCoSimulator(gait.model, HZDController(gait.model, gait), options=MuJoCoOptions(compile=False))._quiet
        is None
    )
    assert (
        MuJoCoSimulator(gait.model, HZDController(gait.model, gait), disturbance=HipForce(force=(5.0, 0.0)))._quiet
        is None
    )


@pytest.mark.parametrize(
    "robot, controller, deviation, kw",
    [
        ("rabbit", "hinf_output_feedback", 0.03, {"terrain": SlopeSequence([3.0, -4.0, 2.0])}),
        ("rabbit", "hinf_output_feedback", 0.03, {"sensor": "noisy"}),  # noise drawn ahead, rewound to what was used
        ("rabbit", "pd_luenberger", 0.1, {}),
        ("rabbit", "hzd", 0.3, {}),  # falls: a strike behind the stance foot
        ("rabbit", "hinf_output_feedback", 0.25, {}),  # falls: the torso on the ground (a fall test in C fires)
        ("five_link_2003", "hzd", 0.03, {}),
        ("three_link", "hzd", 0.03, {}),  # scuffing "ignored": the hidden patch and the buried-foot test
    ],
)
def test_quiet_samples_in_c_are_the_python_loop_bit_for_bit(robot, controller, deviation, kw, run_difference):
    import hinfwalk as hw

    g = hw.load_gait(robot)
    if kw.get("sensor") == "noisy":
        from hinfwalk.sim import JointSensor

        kw = {"sensor": JointSensor(velocities=False, position_noise=2e-3)}
    in_c, in_python = _c_and_python(hw.controller(g, controller), g.model, **kw)
    assert in_c._quiet is not None
    q0, dq0 = g.deviated_initial_state(deviation)
    a, b = in_c.run(q0, dq0, steps=4), in_python.run(q0, dq0, steps=4)
    assert run_difference(a, b) == []
    assert len(a.t) > 100


def test_quiet_samples_stop_at_t_max_as_python_does(gait, run_difference):
    in_c, in_python = _c_and_python(HZDController(gait.model, gait))
    q0, dq0 = gait.initial_state()
    a, b = in_c.run(q0, dq0, steps=5, t_max=0.4567), in_python.run(q0, dq0, steps=5, t_max=0.4567)
    assert a.status == "t_max" and run_difference(a, b) == []


@settings(max_examples=6, deadline=None)
@given(
    deviation=st.floats(0.01, 0.12),
    slopes=st.lists(st.floats(-6.0, 6.0), min_size=1, max_size=3),
    friction=st.sampled_from([0.7, 1.0]),
)
def test_quiet_samples_bit_for_bit_over_starts_slopes_and_contacts(gait, deviation, slopes, friction, run_difference):
    """Any start, slope sequence and friction coefficient: the C loop's run is the Python loop's, bit for bit."""
    ctrl = HZDController(gait.model, gait)
    in_c, in_python = _c_and_python(ctrl, terrain=SlopeSequence(slopes), contact=ContactSettings(friction=friction))
    q0, dq0 = gait.deviated_initial_state(deviation)
    assert run_difference(in_c.run(q0, dq0, steps=2), in_python.run(q0, dq0, steps=2)) == []
