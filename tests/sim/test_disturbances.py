"""Disturbances of the paper's section 5.4: joint friction, hip force, impact map error, measurement sine."""

import casadi as ca
import numpy as np
import pytest

from hinfwalk.control import ZeroTorque
from hinfwalk.model.description import load_description
from hinfwalk.sim import SimOptions, simulate
from hinfwalk.sim.disturbances import (
    CompositeDisturbance,
    Disturbance,
    HipForce,
    ImpactPerturbation,
    JointFriction,
    MeasurementBias,
    MeasurementSine,
    NoDisturbance,
    RandomGeneralizedForce,
)

RABBIT_FRICTION = load_description("rabbit").disturbances.joint_friction  # (88)

UPRIGHT = np.array([np.pi / 2, 0, 0, 0, 0])


def force_fn(model, dist: Disturbance) -> ca.Function:
    """The disturbance's extended generalized force as a numeric function (t, q, dq) -> (7,)."""
    t, q, dq = ca.SX.sym("t"), ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    return ca.Function("w", [t, q, dq], [dist.generalized_force(model, t, q, dq)])


def offset_fn(dist: Disturbance) -> ca.Function:
    t = ca.SX.sym("t")
    return ca.Function("wy", [t], [dist.measurement_offset(t, 5)])


def ev(fn, *args) -> np.ndarray:
    return np.asarray(fn(*args), dtype=float).ravel()


# ---- Coulomb friction --------------------------------------------------------------------


def test_friction_dissipates_and_paper_sign_injects(model):
    rng = np.random.default_rng(0)
    f = force_fn(model, JointFriction(RABBIT_FRICTION))
    f_paper = force_fn(model, JointFriction(RABBIT_FRICTION, paper_sign=True))
    for _ in range(200):
        q = UPRIGHT + rng.uniform(-0.5, 0.5, 5)
        dq = rng.normal(0, 1.0, 5) * rng.choice([1e-3, 1e-2, 1.0], 5)
        w, wp = ev(f, 0.0, q, dq), ev(f_paper, 0.0, q, dq)
        assert w.shape == (7,)
        assert np.all(w[[0, 5, 6]] == 0.0)  # only the joints q2..q5
        assert w[:5] @ dq <= 0.0
        assert np.all(w[1:5] * dq[1:] <= 0.0)  # each joint separately
        assert np.allclose(wp, -w, atol=0)
        if np.any(np.abs(dq[1:]) > 1e-6):
            assert w[:5] @ dq < 0 and wp[:5] @ dq > 0


def test_friction_magnitude_approaches_coulomb_values(model):
    f = force_fn(model, JointFriction(RABBIT_FRICTION))
    dq = np.array([3.0, 0.5, -0.5, 0.2, -0.2])  # |dq| >= 20 smoothing: tanh = 1 - 8e-18
    w = ev(f, 0.0, UPRIGHT, dq)
    assert np.allclose(w[1:5], [-2.1, 1.02, -1.02, 2.1], rtol=0, atol=1e-12)
    # at |dq| = smoothing the regularized sign is tanh(1)
    w_eps = ev(f, 0.0, UPRIGHT, np.full(5, 0.01))
    assert np.allclose(w_eps[1:5], -np.array([2.1, 1.02, 1.02, 2.1]) * np.tanh(1.0), rtol=1e-12)
    # a smaller smoothing gets closer to the exact sign at small speeds
    fs = force_fn(model, JointFriction(RABBIT_FRICTION, smoothing=1e-4))
    assert ev(fs, 0.0, UPRIGHT, np.full(5, 2e-3))[1] == pytest.approx(-2.1, abs=1e-12)
    # the NumPy form agrees
    assert np.allclose(JointFriction(RABBIT_FRICTION).torque(dq), w[:5], atol=1e-15)


def test_friction_removes_energy_in_a_passive_swing(model):
    """Passive robot: energy is conserved without friction, decreases with it,
    increases with the paper's literal sign.
    """
    q0 = UPRIGHT + np.array([-0.05, 0.2, 0.1, 0.3, 0.2])
    dq0 = np.array([0.3, -1.0, 1.5, -1.2, 2.0])
    t_max = 0.08
    energies = {}
    for key, dist in {
        "none": None,
        "friction": JointFriction(RABBIT_FRICTION),
        "paper": JointFriction(RABBIT_FRICTION, paper_sign=True),
    }.items():
        res = simulate(
            model, ZeroTorque(), q0, dq0, steps=1, t_max=t_max, disturbance=dist, options=SimOptions(compile=False)
        )
        assert res.end_time > 0.07, res.fall_reason
        energies[key] = model.energy(res.q, res.dq)
    assert np.abs(energies["none"] - energies["none"][0]).max() < 1e-6
    dE = np.diff(energies["friction"])
    assert np.all(dE <= 1e-9)  # monotone
    assert energies["friction"][-1] < energies["none"][-1] - 0.1
    assert energies["paper"][-1] > energies["none"][-1] + 0.1


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"coefficients": (0, -2.1, 1.02, 1.02, 2.1)}, "coefficients"),
        ({"coefficients": (0.5, 2.1, 1.02, 1.02, 2.1)}, "coefficients\\[0\\]"),
        ({"coefficients": (0, np.nan, 1, 1, 1)}, "coefficients"),
        ({"smoothing": 0.0}, "smoothing"),
        ({"smoothing": -1e-3}, "smoothing"),
    ],
)
def test_friction_bad_parameters(kwargs, field):
    with pytest.raises(ValueError, match=field):
        JointFriction(**{"coefficients": RABBIT_FRICTION, **kwargs})


def test_friction_length_checked_against_the_model(model):
    """One coefficient per coordinate of the model the friction acts on (RABBIT: 5)."""
    q, dq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    with pytest.raises(ValueError, match="coefficients must have one entry per coordinate of the model \\(5\\)"):
        JointFriction((0, 2.1, 1.02, 1.02)).generalized_force(model, 0.0, q, dq)
    with pytest.raises(ValueError, match="coefficients"):
        JointFriction((0.0,))


# ---- force at the hip --------------------------------------------------------------------


def test_hip_force_shifts_ground_reaction_by_minus_f(model):
    rng = np.random.default_rng(1)
    f = np.array([5.0, -3.0])
    fn = force_fn(model, HipForce(force=f))
    for _ in range(5):
        q = UPRIGHT + rng.uniform(-0.4, 0.4, 5)
        dq = np.zeros(5)  # at rest
        w_e = ev(fn, 0.3, q, dq)
        assert np.allclose(w_e, np.asarray(model.casadi.hip_jacobian_e(q)).T @ f, atol=1e-14)
        ddq = rng.normal(size=5)
        grf_f = model.ground_reaction(q, dq, ddq, w_e)
        grf_0 = model.ground_reaction(q, dq, ddq)
        assert np.allclose(grf_f - grf_0, -f, rtol=0, atol=1e-12)


def test_hip_force_momentum_balance(model):
    """With the accelerations it causes: ground force + f + weight = total mass x CoM acceleration."""
    f = np.array([5.0, 2.0])
    dist = HipForce(force=f)
    q = UPRIGHT + np.array([-0.1, 0.3, -0.2, 0.4, 0.5])
    dq = np.zeros(5)
    w_e = ev(force_fn(model, dist), 0.0, q, dq)
    ddq = model.forward_dynamics(q, dq, np.zeros(4), w_e[:5])
    grf = model.ground_reaction(q, dq, ddq, w_e)
    p = model.params
    masses = {
        "stance_tibia": p.tibia_mass,
        "stance_femur": p.femur_mass,
        "torso": p.torso_mass,
        "swing_femur": p.femur_mass,
        "swing_tibia": p.tibia_mass,
    }
    qs = model.sym.q
    com = sum(m * model.sym.coms[k] for k, m in masses.items()) / p.total_mass
    J = ca.Function("Jc", [qs], [ca.jacobian(com, qs)])
    a_com = np.asarray(J(q)) @ ddq  # dq = 0: no velocity-product terms
    assert np.allclose(grf + f + np.array([0.0, -p.total_mass * p.gravity]), p.total_mass * a_com, atol=1e-9)


def test_hip_force_starts_at_start(model):
    fn = force_fn(model, HipForce(force=(5.0, 0.0), start=0.2))
    q = UPRIGHT + 0.1
    assert np.all(ev(fn, 0.1999, q, np.zeros(5)) == 0.0)
    assert np.allclose(ev(fn, 0.2, q, np.zeros(5))[5:], [5.0, 0.0])
    # float time also works (Python evaluation)
    w = HipForce(start=0.2).generalized_force(model, 0.5, ca.DM(q), ca.DM(np.zeros(5)))
    assert np.allclose(np.asarray(ca.evalf(w)).ravel()[5:], [5.0, 0.0])


@pytest.mark.parametrize(
    "kwargs, field",
    [({"force": (1.0, 2.0, 3.0)}, "force"), ({"force": (np.inf, 0)}, "force"), ({"start": -1.0}, "start")],
)
def test_hip_force_bad_parameters(kwargs, field):
    with pytest.raises(ValueError, match=field):
        HipForce(**kwargs)


# ---- impact map perturbation ---------------------------------------------------------------


def test_impact_perturbation_scales_velocities(model):
    q = np.array([1.3, 0.2, -0.1, 0.4, 0.3])
    dq = np.array([-1.0, 0.5, 0.2, -0.3, 0.1])
    qp, dqp = ImpactPerturbation(0.05).impact(3, q, dq)
    assert np.array_equal(qp, q) and qp is not q
    assert np.allclose(dqp, 1.05 * dq, rtol=1e-15)
    _, dqm = ImpactPerturbation(-0.5).impact(0, q, dq)
    assert np.allclose(dqm, 0.5 * dq)


def test_impact_perturbation_in_simulation(model):
    from test_simulator import near_strike_state

    q0, dq0 = near_strike_state(model)
    res = simulate(
        model,
        ZeroTorque(),
        q0,
        dq0,
        steps=1,
        t_max=0.5,
        disturbance=ImpactPerturbation(0.05),
        options=SimOptions(compile=False),
    )
    assert res.steps == 1, res.fall_reason
    imp = model.impact(res.impact_q_minus[0], res.impact_dq_minus[0])
    assert np.allclose(res.impact_q_plus[0], imp.q, atol=1e-14)
    assert np.allclose(res.impact_dq_plus[0], 1.05 * imp.dq, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("fraction", [0.51, -0.6, np.nan, "a"])
def test_impact_perturbation_bad_fraction(fraction):
    with pytest.raises(ValueError, match="fraction"):
        ImpactPerturbation(fraction)


# ---- sinusoidal measurement disturbance ----------------------------------------------------


def test_measurement_sine_values():
    fn = offset_fn(MeasurementSine())
    for t in [0.0, 0.3, 1.0, np.pi / 4, 7.7]:
        assert np.allclose(ev(fn, t), 0.05 * np.sin(2 * t) * np.ones(5), rtol=0, atol=1e-15)
    d = MeasurementSine(amplitude=0.1, omega=3.0, joints=(0, 3))
    w = ev(offset_fn(d), 0.5)
    assert np.allclose(w, [0.1 * np.sin(1.5), 0, 0, 0.1 * np.sin(1.5), 0], atol=1e-15)
    assert np.allclose(d.signal(0.5), w, atol=1e-15)
    assert d.signal(np.array([0.0, 0.5])).shape == (2, 5)
    # a float t gives a constant expression
    assert np.allclose(np.asarray(ca.evalf(d.measurement_offset(0.5, 5))).ravel(), w)


def test_measurement_joints_checked_against_the_model():
    """Joint indices beyond the robot's coordinates are named when the offset is built for it."""
    t = ca.SX.sym("t")
    for d in (MeasurementSine(joints=(0, 5)), MeasurementBias(joints=(5,))):
        with pytest.raises(ValueError, match="joints must be indices of measured positions in \\[0, 4\\]"):
            d.measurement_offset(t, 5)
        assert d.measurement_offset(t, 6).shape == (6, 1)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"amplitude": np.nan}, "amplitude"),
        ({"omega": -1.0}, "omega"),
        ({"joints": (1, 1)}, "joints"),
        ({"joints": ()}, "joints"),
        ({"joints": (0.5,)}, "joints"),
    ],
)
def test_measurement_sine_bad_parameters(kwargs, field):
    with pytest.raises(ValueError, match=field):
        MeasurementSine(**kwargs)


# ---- combinations ------------------------------------------------------------------------


def test_composite_combines_the_new_disturbances(model):
    parts = [
        JointFriction(RABBIT_FRICTION),
        HipForce(),
        ImpactPerturbation(0.05),
        MeasurementSine(),
        RandomGeneralizedForce(1.0, 0.5, seed=3),
        NoDisturbance(),
    ]
    comp = CompositeDisturbance(parts)
    q = UPRIGHT + np.array([-0.1, 0.2, 0.1, 0.3, 0.2])
    dq = np.array([-0.5, 0.4, -0.3, 0.2, -0.1])
    t = 0.21
    total = ev(force_fn(model, comp), t, q, dq)
    summed = sum(ev(force_fn(model, p), t, q, dq) for p in parts)
    assert np.allclose(total, summed, atol=1e-12)
    assert np.abs(total).max() > 1.0
    assert np.allclose(ev(offset_fn(comp), 1.0), 0.05 * np.sin(2.0))
    _, dqp = CompositeDisturbance([ImpactPerturbation(0.1), ImpactPerturbation(0.1)]).impact(0, q, dq)
    assert np.allclose(dqp, 1.21 * dq)
    with pytest.raises(TypeError, match="parts\\[1\\]"):
        CompositeDisturbance([JointFriction(RABBIT_FRICTION), "friction"])


def test_random_force_still_works(model):
    d = RandomGeneralizedForce(2.0, 0.4, seed=0)
    fn = force_fn(model, d)
    w = ev(fn, 0.1, UPRIGHT, np.zeros(5))
    assert np.allclose(w[:5], d.signal(0.1)) and np.all(w[5:] == 0)
    assert np.all(ev(fn, 0.5, UPRIGHT, np.zeros(5)) == 0)
