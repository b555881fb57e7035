"""Properties of the generic model, for every shipped robot (D SPD, D' - 2C skew, energy, impacts, relabeling)."""

import casadi as ca
import numpy as np
import pytest
from _model_helpers import pre_impact_state, upright
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from hinfwalk.model import HybridBipedModel, list_robots, load
from hinfwalk.model.symbolic import derive_reference

seeds = st.integers(0, 2**32 - 1)


def rand(m, seed, scale_q=np.pi, scale_dq=8.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-scale_q, scale_q, m.n), rng.uniform(-scale_dq, scale_dq, m.n)


def test_shipped_robots():
    assert list_robots() == ["five_link_2003", "rabbit", "three_link"]
    sizes = {r: (load(r).n, load(r).n_u) for r in list_robots()}
    assert sizes == {"five_link_2003": (5, 4), "rabbit": (5, 4), "three_link": (3, 2)}


def test_interface_sizes_and_conventions(robot):
    m = robot
    assert isinstance(m, HybridBipedModel)
    assert m.B.shape == (m.n, m.n_u) and m.relabel.shape == (m.n, m.n) and m.torque_relabel.shape == (m.n_u, m.n_u)
    assert m.n_e == m.n + 2 and m.unactuated == 0 and list(m.actuated) == list(range(1, m.n))
    assert {"stance_foot", "swing_foot", "hip"} <= set(m.point_names)
    assert set(m.fall_points) <= set(m.point_names)
    assert len(m.coordinate_labels) == m.n and len(m.torque_labels) == m.n_u
    assert m.scuffing in ("fall", "ignored") and m.strike_min_x >= 0
    # the relabeling is an involution; torques are permuted (the same physical motors)
    assert np.array_equal(m.relabel @ m.relabel, np.eye(m.n))
    assert np.array_equal(m.torque_relabel @ m.torque_relabel, np.eye(m.n_u))
    assert np.array_equal(np.abs(m.torque_relabel).sum(axis=0), np.ones(m.n_u))
    # the same joints' coordinates are swapped, and the held torques follow them
    assert np.array_equal(m.B.T @ m.relabel @ m.B, m.torque_relabel)
    # CasADi function sizes
    assert m.casadi.D.size_out(0) == (m.n, m.n)
    assert m.casadi.forward_dynamics.size_in(2) == (m.n_u, 1)
    assert m.casadi.extended_inertia.size_out(0) == (m.n + 2, m.n + 2)
    assert m.casadi.points.size_out(0) == (2, len(m.point_names))


@settings(max_examples=40, deadline=None)
@given(seed=seeds)
def test_inertia_spd_and_Ddot_minus_2C_skew(robot, seed):
    m = robot
    q, dq = rand(m, seed)
    D = m.D(q)
    assert np.abs(D - D.T).max() < 1e-13
    assert np.linalg.eigvalsh(D).min() > 1e-4
    eps = 1e-6
    Ddot = (m.D(q + eps * dq) - m.D(q - eps * dq)) / (2 * eps)
    N = Ddot - 2 * m.C(q, dq)
    assert np.abs(N + N.T).max() < 1e-7 * (1 + np.abs(Ddot).max())
    assert np.allclose(m.H(q, dq), m.C(q, dq) @ dq + m.G(q), atol=1e-10, rtol=0)


def test_gravity_is_gradient_of_potential(robot):
    m = robot
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, m.n)
        eps = 1e-6
        num = np.array(
            [(m.potential_energy(q + eps * e) - m.potential_energy(q - eps * e)) / (2 * eps) for e in np.eye(m.n)]
        )
        assert np.allclose(num, m.G(q), atol=1e-7)


def test_against_independent_derivation(robot):
    """Production formulas (absolute angles, complex coefficients) vs homogeneous transforms + Christoffel: 1e-10."""
    m = robot
    ref = derive_reference(m.description)
    f = ca.Function("ref", [ref.q, ref.dq], [ref.D, ref.G, ref.H, ref.De])
    fp = ca.Function("pts", [ref.q], [ca.horzcat(*[ref.points[k] for k in m.point_names])])
    rng = np.random.default_rng(2)
    for _ in range(30):
        q, dq = rng.uniform(-np.pi, np.pi, m.n), rng.uniform(-8, 8, m.n)
        D, G, H, De = (np.array(v) for v in f(q, dq))
        assert np.abs(D - m.D(q)).max() < 1e-10
        assert np.abs(G.ravel() - m.G(q)).max() < 1e-10
        assert np.abs(H.ravel() - m.H(q, dq)).max() < 1e-10
        assert np.abs(De - m.extended_inertia(q)).max() < 1e-10
        pts = m.points(q)
        assert np.abs(np.array(fp(q)) - np.stack([pts[k] for k in m.point_names], axis=1)).max() < 1e-12


def test_passive_swing_conserves_energy(robot):
    m = robot
    q0 = upright(m) + np.random.default_rng(3).uniform(-0.3, 0.3, m.n)
    x0 = np.concatenate([q0, np.zeros(m.n)])
    n = m.n
    sol = solve_ivp(
        lambda _, x: np.concatenate([x[n:], m.forward_dynamics(x[:n], x[n:])]),
        (0, 0.4),
        x0,
        method="DOP853",
        rtol=1e-11,
        atol=1e-11,
        dense_output=False,
    )
    E = np.array([m.energy(x[:n], x[n:]) for x in sol.y.T])
    scale = m.total_mass * m.gravity * m.leg_length
    assert np.abs(E - E[0]).max() < 1e-8 * scale
    assert np.abs(sol.y[n:, -1]).max() > 0.1  # it did move


def _angular_momentum(m, q, dq, p0, dp0, point):
    sym = m.sym
    L = 0.0
    w = m.topology.T @ dq
    for k, label in enumerate(m.topology.link_labels):
        pos = np.array(ca.Function("p", [sym.q], [sym.coms[label]])(q)).ravel() + p0 - point
        vel = (
            np.array(ca.Function("v", [sym.q, sym.dq], [ca.jtimes(sym.coms[label], sym.q, sym.dq)])(q, dq)).ravel()
            + dp0
        )
        L += m.topology.masses[k] * (pos[0] * vel[1] - pos[1] * vel[0]) + m.topology.inertias[k] * w[k]
    return L


def test_impact_conserves_angular_momentum_about_the_striking_foot(robot):
    m = robot
    rng = np.random.default_rng(7)
    for _ in range(3):
        q, dq = pre_impact_state(m, rng)
        res = m.impact(q, dq)
        contact = m.points(q)["swing_foot"]
        dq_old = m.relabel @ res.dq
        before = _angular_momentum(m, q, dq, np.zeros(2), np.zeros(2), contact)
        after = _angular_momentum(m, q, dq_old, np.zeros(2), res.lift_velocity, contact)
        assert after == pytest.approx(before, rel=1e-10, abs=1e-10)
        # the striking foot is at rest afterwards, the impulse explains the jump, energy is lost
        dqe_plus = np.concatenate([dq_old, res.lift_velocity])
        dqe_minus = np.concatenate([dq, np.zeros(2)])
        E = m.swing_foot_jacobian_e(q)
        De = m.extended_inertia(q)
        assert np.abs(E @ dqe_plus).max() < 1e-12
        assert np.allclose(De @ (dqe_plus - dqe_minus), E.T @ res.impulse, atol=1e-10)
        assert 0.5 * dqe_plus @ De @ dqe_plus <= m.kinetic_energy(q, dq) + 1e-12
        assert res.impulse[1] > 0


def test_relabeling_swaps_the_legs(robot):
    m = robot
    q = upright(m) + np.random.default_rng(1).uniform(-0.4, 0.4, m.n)
    before, after = m.points(q), m.points(m.relabel @ q)
    shift = before["swing_foot"]
    for name in m.point_names:
        other = name.replace("stance_", "@").replace("swing_", "stance_").replace("@", "swing_")
        assert np.allclose(after[name], before[other] - shift, atol=1e-12), name


def test_phase_variable_is_the_foot_hip_angle(robot):
    m = robot
    assert m.description.phase.kind == "foot_hip"
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = upright(m) + rng.uniform(-0.5, 0.5, m.n)
        hip = m.points(q)["hip"]
        assert np.arctan2(hip[1], hip[0]) == pytest.approx(float(m.phase(q)), abs=1e-12)
    # walking forward (the stance leg pivots clockwise) theta decreases
    assert m.phase_row[0] > 0


def test_upright_posture(robot):
    m = robot
    p = m.points(upright(m))
    assert np.allclose(p["stance_foot"], 0) and np.allclose(p["swing_foot"], 0, atol=1e-15)
    assert np.allclose(p["hip"], [0, m.leg_length], atol=1e-15)
    assert m.swing_foot_height(upright(m)) == pytest.approx(0.0, abs=1e-15)


def test_forward_dynamics_and_batches(robot):
    m = robot
    rng = np.random.default_rng(4)
    Q, dQ = rng.uniform(-1, 1, (6, m.n)), rng.uniform(-1, 1, (6, m.n))
    tau, w = rng.normal(size=m.n_u), rng.normal(size=m.n)
    ddq = m.forward_dynamics(Q[0], dQ[0], tau, w)
    assert np.allclose(m.D(Q[0]) @ ddq + m.H(Q[0], dQ[0]), m.B @ tau + w, atol=1e-10)
    Db = m.D(Q)
    assert Db.shape == (6, m.n, m.n)
    for i in range(6):
        assert np.allclose(Db[i], m.D(Q[i]), atol=1e-14)
    assert m.points(Q)["hip"].shape == (6, 2)
    with pytest.raises(ValueError, match="q"):
        m.D(np.zeros(m.n + 1))


def test_point_velocities_are_time_derivatives(robot):
    m = robot
    q, dq = rand(m, 5, 1.0, 2.0)
    eps = 1e-6
    v = m.point_velocities(q, dq)
    pp, pm = m.points(q + eps * dq), m.points(q - eps * dq)
    for k in v:
        assert np.allclose(v[k], (pp[k] - pm[k]) / (2 * eps), atol=1e-8)


def test_ground_reaction_balances_the_weight_at_rest(robot):
    """Standing still with the torques that hold it: F = (0, m g)."""
    m = robot
    q = upright(m)
    grf = m.ground_reaction(q, np.zeros(m.n), np.zeros(m.n))
    assert np.allclose(grf, [0.0, m.total_mass * m.gravity], atol=1e-9)
