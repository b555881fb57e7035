"""The rigid impact map (SPEC section 2, Westervelt et al. 2007)."""

import casadi as ca
import numpy as np
import pytest

from hinfwalk.model import RELABEL, rabbit


def pre_impact_state(rng):
    """A configuration with the swing foot ahead on the ground and a downward swing-foot velocity."""
    m = rabbit()
    for _ in range(1000):
        # legs symmetric about the vertical: theta = pi/2 - b, swing leg mirrored
        b = rng.uniform(0.15, 0.35)
        k1, k2 = rng.uniform(0.0, 0.4, 2)
        torso = rng.uniform(-0.2, 0.2)
        q2 = k1
        q1 = np.pi / 2 - b - q2 / 2
        # choose the swing leg so its foot is near the ground, then fix height by the swing femur
        q3 = torso
        q5 = k2
        best = None
        for q4 in np.linspace(-1.5, 1.5, 3001):
            q = np.array([q1, q2, q3, q4, q5])
            hgt = m.swing_foot_height(q)
            x = m.points(q)["swing_foot"][0]
            if x > 0.1 and (best is None or abs(hgt) < abs(best[1])):
                best = (q, hgt)
        if best is not None and abs(best[1]) < 2e-3:
            q = best[0]
            dq = rng.uniform(-2, 2, 5)
            dq[0] = -abs(dq[0]) - 0.5
            v = m.point_velocities(q, dq)["swing_foot"]
            if v[1] < -0.05:
                return q, dq
    raise RuntimeError("no pre-impact state found")


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(7)
    return [pre_impact_state(rng) for _ in range(6)]


def angular_momentum_about(model, q, dq, p0, dp0, point):
    """Angular momentum of the links about ``point`` from CoM velocities (independent of D_e)."""
    sym = model.sym
    p = model.params
    qs, dqs = sym.q, sym.dq
    # world CoM positions: pinned-model CoM + stance foot position
    links = [
        ("stance_tibia", p.tibia_mass, p.tibia_inertia, [1, 0, 0, 0, 0]),
        ("stance_femur", p.femur_mass, p.femur_inertia, [1, 1, 0, 0, 0]),
        ("torso", p.torso_mass, p.torso_inertia, [1, 1, 1, 0, 0]),
        ("swing_femur", p.femur_mass, p.femur_inertia, [1, 1, 1, -1, 0]),
        ("swing_tibia", p.tibia_mass, p.tibia_inertia, [1, 1, 1, -1, -1]),
    ]
    L = 0.0
    for name, mass, inertia, w in links:
        pos = ca.Function("p", [qs], [sym.coms[name]])
        vel = ca.Function("v", [qs, dqs], [ca.jtimes(sym.coms[name], qs, dqs)])
        r = np.array(pos(q)).ravel() + p0 - point
        v = np.array(vel(q, dq)).ravel() + dp0
        L += mass * (r[0] * v[1] - r[1] * v[0]) + inertia * float(np.dot(w, dq))
    return L


@pytest.mark.parametrize("rotor", [True, False])
def test_angular_momentum_about_the_striking_foot_is_conserved(states, rotor):
    m = rabbit(rotor_inertia=rotor)
    for q, dq in states:
        res = m.impact(q, dq)
        contact = m.points(q)["swing_foot"]
        L_before = angular_momentum_about(m, q, dq, np.zeros(2), np.zeros(2), contact)
        dq_old_labels = RELABEL @ res.dq  # R is an involution
        L_after = angular_momentum_about(m, q, dq_old_labels, np.zeros(2), res.lift_velocity, contact)
        assert L_after == pytest.approx(L_before, rel=1e-10, abs=1e-10)


def test_new_stance_foot_at_rest_and_impulse_consistent(model, states):
    for q, dq in states:
        res = model.impact(q, dq)
        dq_old = RELABEL @ res.dq
        dqe_plus = np.concatenate([dq_old, res.lift_velocity])
        dqe_minus = np.concatenate([dq, np.zeros(2)])
        E = model.swing_foot_jacobian_e(q)
        assert np.abs(E @ dqe_plus).max() < 1e-12  # the striking foot is at rest afterwards
        De = model.extended_inertia(q)
        # D_e (dq+ - dq-) = E^T F: the impulse is what changed the momentum
        assert np.allclose(De @ (dqe_plus - dqe_minus), E.T @ res.impulse, atol=1e-10)
        assert res.impulse[1] > 0  # a foot moving down is pushed up


def test_relabeling_of_positions(model, states):
    for q, dq in states:
        res = model.impact(q, dq)
        assert np.allclose(res.q, RELABEL @ q)
        # the new swing foot is the old stance foot: on the ground, behind
        p = model.points(res.q)
        assert p["swing_foot"][1] == pytest.approx(0.0, abs=3e-3)
        assert p["swing_foot"][0] < 0


def test_impact_is_linear_in_velocity(model, states):
    q, dq = states[0]
    a = model.impact(q, dq)
    b = model.impact(q, 2.5 * dq)
    assert np.allclose(b.dq, 2.5 * a.dq, atol=1e-12)
    assert np.allclose(b.impulse, 2.5 * a.impulse, atol=1e-10)


def test_impact_dissipates_kinetic_energy(model, states):
    for q, dq in states:
        res = model.impact(q, dq)
        before = model.kinetic_energy(q, dq)
        # kinetic energy after, in the extended model (the old stance foot may move)
        dqe = np.concatenate([RELABEL @ res.dq, res.lift_velocity])
        after = 0.5 * dqe @ model.extended_inertia(q) @ dqe
        assert after <= before + 1e-12
