"""Contact-aware torque: the in-sample QP against independent solutions (enumeration, SLSQP)."""

import itertools

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from hinfwalk.control.contact import (
    ContactLimits,
    _force_space_projector,
    _project_polyhedron,
    contact_aware_torque,
    force_map,
)
from hinfwalk.gait import load


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def projection():
    p, R, d = ca.SX.sym("p", 4), ca.SX.sym("R", 3, 4), ca.SX.sym("d", 3)
    return ca.Function("proj", [p, R, d], [_project_polyhedron(p, R, d)])


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_force_space_projection_equals_the_polyhedron_projection(seed):
    """The controller's 2-D form (force polygon, metric (Lam Lam^T)^-1) gives the exact projection."""
    rng = np.random.default_rng(seed)
    a_s, L_s, p_s = ca.SX.sym("a", 2), ca.SX.sym("L", 2, 4), ca.SX.sym("p", 4)
    f = ca.Function("fs", [a_s, L_s, p_s], [_force_space_projector(a_s, L_s, 0.45, 40.0)(p_s)])
    Lam, a, p = rng.normal(size=(2, 4)), rng.normal(size=2) * 100, rng.normal(size=4) * 50
    N = np.array([[0.0, 1.0], [-1.0, 0.45], [1.0, 0.45]])
    x = np.asarray(f(a, Lam, p)).ravel()
    assert np.allclose(
        x, _kkt_projection(p, N @ Lam, N @ a - np.array([40.0, 0, 0])), atol=1e-7 * (1 + np.abs(p).max())
    )


def _kkt_projection(p, R, d):
    """Projection onto {R x + d >= 0} by enumerating active sets and checking KKT (reference)."""
    best = None
    for k in range(4):
        for S in itertools.combinations(range(3), k):
            S = list(S)
            x = p.copy()
            if S:
                A = R[S]
                lam = np.linalg.lstsq(A @ A.T, -(A @ p + d[S]), rcond=None)[0]
                if np.any(lam < -1e-9):
                    continue
                x = p + A.T @ lam
            if np.all(R @ x + d >= -1e-7):
                dist = np.sum((x - p) ** 2)
                if best is None or dist < best[0]:
                    best = (dist, x)
    return best[1]


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**6), rank2=st.booleans())
def test_polyhedron_projection_is_exact(projection, seed, rank2):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=4) * 50
    if rank2:  # the physical case: three constraints on a 2-D force, R = N Lambda
        N = np.array([[0.0, 1.0], [-1.0, 0.45], [1.0, 0.45]])
        Lam = rng.normal(size=(2, 4))
        R, d = N @ Lam, N @ rng.normal(size=2) * 100 - np.array([40.0, 0, 0])
    else:
        R, d = rng.normal(size=(3, 4)), rng.normal(size=3) * 20
    x = np.asarray(projection(p, R, d)).ravel()
    assert np.allclose(x, _kkt_projection(p, R, d), atol=1e-8 * (1 + np.abs(p).max()))


@pytest.fixture(scope="module")
def qp(gait):
    m = gait.model
    q, dq, tc = ca.SX.sym("q", 5), ca.SX.sym("dq", 5), ca.SX.sym("tc", 4)
    lim = ContactLimits(mu_c=0.45, f_min=40.0, torque_max=150.0)
    tau, diag = contact_aware_torque(m, q, dq, tc, lim)
    a, L = force_map(m, q, dq)
    return ca.Function("qp", [q, dq, tc], [tau, diag]), ca.Function("fm", [q, dq], [a, L]), lim


def test_force_map_is_the_ground_reaction(gait, qp):
    _, fm, _ = qp
    m = gait.model
    rng = np.random.default_rng(0)
    q0, dq0 = gait.initial_state()
    for _ in range(10):
        q, dq, tau = q0 + 0.05 * rng.normal(size=5), dq0 + 0.2 * rng.normal(size=5), 50 * rng.normal(size=4)
        a, L = (np.asarray(v) for v in fm(q, dq))
        F = m.ground_reaction(q, dq, m.forward_dynamics(q, dq, tau))
        assert np.allclose(a.ravel() + L @ tau, F, atol=1e-9 * (1 + np.abs(F).max()))


def test_qp_matches_slsqp_and_keeps_the_limits(gait, qp):
    f, fm, lim = qp
    rng = np.random.default_rng(1)
    q0, dq0 = gait.initial_state()
    worst_tau, worst_force, acted = 0.0, 0.0, 0
    errs = []
    for _ in range(150):
        q, dq = q0 + 0.05 * rng.normal(size=5), dq0 * (1 + 0.1 * rng.normal(size=5))
        tc = 150 * rng.normal(size=4)
        tau, diag = (np.asarray(v).ravel() for v in f(q, dq, tc))
        a, L = (np.asarray(v) for v in fm(q, dq))
        a = a.ravel()
        assert np.all(np.abs(tau) <= lim.torque_max + 1e-12)
        F = a + L @ tau
        worst_force = max(worst_force, lim.f_min - F[1], abs(F[0]) - lim.mu_c * F[1])
        # the closures are used by the minimize() of this iteration only
        cons = [
            {
                "type": "ineq",
                "fun": lambda x: np.array(
                    [
                        a[1] + L[1] @ x - lim.f_min,  # noqa: B023
                        lim.mu_c * (a[1] + L[1] @ x) - (a[0] + L[0] @ x),  # noqa: B023
                        lim.mu_c * (a[1] + L[1] @ x) + (a[0] + L[0] @ x),  # noqa: B023
                    ]
                ),
            }
        ]
        ref = minimize(
            lambda x: np.sum((x - tc) ** 2),  # noqa: B023
            np.clip(tc, -150, 150),
            method="SLSQP",
            bounds=[(-150, 150)] * 4,
            constraints=cons,
            options={"ftol": 1e-12, "maxiter": 500},
        )
        if ref.success:
            worst_tau = max(worst_tau, np.abs(ref.x - tau).max())
            errs.append(np.abs(ref.x - tau).max())
        acted += diag[0] > 1e-9
        assert diag[0] == pytest.approx(np.linalg.norm(tau - tc), abs=1e-9)
    assert acted > 50  # the random commands do violate the limits
    assert worst_tau < 1e-2  # N m, after the default 4 Dykstra iterations
    assert worst_force < 0.1  # N


def test_a_command_within_the_limits_is_untouched(gait, qp):
    f, _, _ = qp
    q, dq = gait.initial_state()
    m = gait.model
    # the nominal torque at the start of the step is well inside the cone
    orb = gait.orbit()
    tau_nom = np.asarray(orb.torque[orb.i_plus], dtype=float)
    tau, diag = (np.asarray(v).ravel() for v in f(q, dq, tau_nom))
    F = m.ground_reaction(q, dq, m.forward_dynamics(q, dq, tau_nom))
    assert F[1] > 40 and abs(F[0]) < 0.45 * F[1]
    assert np.array_equal(tau, tau_nom) and diag[0] == 0.0


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"mu_c": 0.0}, "mu_c"),
        ({"mu_c": float("nan")}, "mu_c"),
        ({"f_min": -1.0}, "f_min"),
        ({"torque_max": 0.0}, "torque_max"),
        ({"torque_max": -5.0}, "torque_max"),
        ({"iterations": 0}, "iterations"),
        ({"iterations": 21}, "iterations"),
    ],
)
def test_bad_limits_name_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        ContactLimits(**kw)


def test_mu_c_must_be_below_the_ground(gait):
    with pytest.raises(ValueError, match="mu_c"):
        ContactLimits(mu_c=0.6).check_ground(0.6)


def test_more_iterations_converge(gait):
    """Dykstra's iterations approach the SQP solution: the error falls with the number of iterations."""
    m = gait.model
    q, dq, tc = ca.SX.sym("q", 5), ca.SX.sym("dq", 5), ca.SX.sym("tc", 4)
    rng = np.random.default_rng(2)
    q0, dq0 = gait.initial_state()
    fns = {
        k: ca.Function("qp", [q, dq, tc], [contact_aware_torque(m, q, dq, tc, ContactLimits(iterations=k))[0]])
        for k in (2, 4, 20)
    }
    gaps = {2: [], 4: []}
    for _ in range(60):
        args = (q0 + 0.05 * rng.normal(size=5), dq0 * (1 + 0.1 * rng.normal(size=5)), 200 * rng.normal(size=4))
        ref = np.asarray(fns[20](*args)).ravel()
        for k in gaps:
            gaps[k].append(np.abs(np.asarray(fns[k](*args)).ravel() - ref).max())
    assert max(gaps[4]) <= max(gaps[2]) and np.mean(gaps[4]) < 0.5 * np.mean(gaps[2]) + 1e-9
