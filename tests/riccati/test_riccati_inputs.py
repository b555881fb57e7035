"""Input validation (ValueError naming the argument) and RiccatiError reporting."""

import pickle

import numpy as np
import pytest

from hinfwalk.riccati import (
    RiccatiError,
    find_gamma_min,
    solve_periodic_dre,
    solve_periodic_filter_riccati,
    solve_periodic_riccati,
)

n = 3
A = -np.eye(n) + 0.1 * np.arange(n * n).reshape(n, n) / n**2
B1 = np.ones((n, 2)) * 0.2
B2 = np.eye(n)[:, :2]
C1 = np.eye(n)
C2 = np.eye(n)[:2]
J = 0.8 * np.eye(n)
GOOD = dict(A=A, B1=B1, B2=B2, C1=C1, period=1.0, jump=J, gamma=5.0, eps=1e-2)


def _call(**over):
    kw = dict(GOOD, n_grid=50)
    kw.update(over)
    return solve_periodic_riccati(**kw)


def test_good_inputs_solve():
    sol = _call()
    assert sol.spectral_radius < 1


@pytest.mark.parametrize(
    "over, match",
    [
        (dict(A=np.eye(2)), r"B1 must have shape \(2, N\)"),
        (dict(A=np.ones((3, 4))), r"A must be square"),
        (dict(B1=np.ones((4, 2))), r"B1 must have shape \(3, N\)"),
        (dict(B2=np.ones(3)), r"B2 must have shape \(3, N\)"),
        (dict(C1=np.ones((2, 4))), r"C1 must have shape \(N, 3\)"),
        (dict(jump=np.eye(2)), r"jump must have shape \(3, 3\)"),
        (dict(C1=np.array([[np.nan, 0, 0]])), r"C1 must be finite"),
        (dict(A=np.full((3, 3), np.inf)), r"A must be finite"),
        (dict(eps=-1e-3), r"eps must be finite and >= 0"),
        (dict(eps=np.nan), r"eps must be finite"),
        (dict(gamma=0.0), r"gamma must be finite and > 0"),
        (dict(gamma=-2.0), r"gamma must be finite and > 0"),
        (dict(period=0.0), r"period must be finite and > 0"),
        (dict(period=-1.0), r"period must be finite and > 0"),
        (dict(B1=lambda t: np.ones((2, 2))), r"B1\(t=0\) must have shape \(3, N\)"),
        (dict(A=lambda t: np.eye(3) if t < 0.5 else np.eye(2)), r"A\(t=0\.5\d*\) must have shape \(3, 3\)"),
        (dict(B1=lambda t: np.full((3, 2), np.nan)), r"B1\(t=0\) must be finite"),
        (dict(B2=lambda t: np.eye(3)[:, :2] * (np.nan if t > 0.5 else 1.0)), r"B2\(t=0\.5\d*\) must be finite"),
        (dict(A=(np.linspace(0, 0.5, 5), np.zeros((5, 3, 3)))), r"A sample times must cover \[0, period\]"),
        (dict(A=(np.array([0, 0.5, 0.4, 1.0]), np.zeros((4, 3, 3)))), r"A sample times must be strictly increasing"),
        (dict(A=(np.linspace(0, 1, 5), np.zeros((4, 3, 3)))), r"A sample values must have shape \(5, N, N\)"),
        (dict(jump_weight=-np.eye(3)), r"jump_weight must be positive semidefinite"),
        (dict(jump_weight=np.triu(np.ones((3, 3)))), r"jump_weight must be symmetric"),
        (dict(jump_weight=-1.0), r"jump_weight must be finite and >= 0"),
        (dict(method="rk4"), r"method must be one of"),
        (dict(n_grid=3), r"n_grid must be an integer >= 5"),
        (dict(grid=np.linspace(0, 0.9, 10)), r"grid must run from 0 to period"),
        (dict(grid=np.array([0, 0.2, 0.1, 0.5, 0.7, 1.0])), r"grid must be strictly increasing"),
        (dict(tol=0.0), r"tol must be finite and > 0"),
        (dict(max_iter=0), r"max_iter must be an integer >= 1"),
        (dict(bound=-1.0), r"bound must be finite and > 0"),
    ],
)
def test_bad_inputs_raise_value_error(over, match):
    with pytest.raises(ValueError, match=match):
        _call(**over)


def test_bad_inputs_general_core_and_filter():
    with pytest.raises(ValueError, match=r"Q must have shape \(3, 3\)"):
        solve_periodic_dre(A, np.eye(2), np.zeros((3, 3)), 1.0, J)
    with pytest.raises(ValueError, match=r"S must be symmetric"):
        solve_periodic_dre(A, np.eye(3), np.triu(np.ones((3, 3))), 1.0, J, n_grid=20)
    with pytest.raises(ValueError, match=r"direction must be one of"):
        solve_periodic_dre(A, np.eye(3), np.zeros((3, 3)), 1.0, J, direction="sideways")
    P = _call()
    kw = dict(A=A, B1=B1, B2=B2, C2=C2, P=P, period=1.0, jump=J, gamma=5.0, eps=1e-2)
    with pytest.raises(ValueError, match=r"P must be a PeriodicRiccatiSolution"):
        solve_periodic_filter_riccati(**dict(kw, P=np.eye(3)))
    with pytest.raises(ValueError, match=r"period must equal P.period"):
        solve_periodic_filter_riccati(**dict(kw, period=2.0))
    with pytest.raises(ValueError, match=r"gamma must equal P.gamma"):
        solve_periodic_filter_riccati(**dict(kw, gamma=6.0))
    with pytest.raises(ValueError, match=r"C2 must have shape \(N, 3\)"):
        solve_periodic_filter_riccati(**dict(kw, C2=np.ones((2, 2))))
    with pytest.raises(TypeError, match="unexpected keyword"):
        solve_periodic_filter_riccati(**kw, colour="red")
    with pytest.raises(ValueError, match=r"rtol must be finite and > 0"):
        find_gamma_min(A, B1, B2, C1, 1.0, J, 1e-2, rtol=0)


def test_finite_escape_reports_time():
    """-dp/dt = 1 + p^2 (gamma = 1) escapes backward after pi/2: at t = 2 - pi/2 for T = 2."""
    for method, tol in (("magnus", 2e-3), ("ode", 1e-6)):
        with pytest.raises(RiccatiError) as info:
            solve_periodic_riccati([[0.0]], [[1.0]], [[0.0]], [[1.0]], 2.0, [[1.0]], 1.0, 0.0, method=method)
        err = info.value
        assert err.kind == "finite_escape"
        assert err.gamma == 1.0
        assert err.time == pytest.approx(2.0 - np.pi / 2, abs=tol)
        assert str(err).startswith(
            "no bounded positive definite periodic solution for gamma = 1: "
            f"finite escape at t = {err.time:.4g} s (||P||"
        )


def test_not_stabilizing_and_not_positive_definite():
    """-dp/dt = 2p - 1 has the periodic solution p = 1/2 > 0 with closed loop e^(1) > 1;
    -dp/dt = -2p - 1 has p = -1/2 < 0."""
    with pytest.raises(RiccatiError) as info:
        solve_periodic_dre([[1.0]], [[-1.0]], [[0.0]], 1.0, [[1.0]], n_grid=100)
    assert info.value.kind == "not_stabilizing" and info.value.gamma is None
    assert "2.71828 >= 1" in str(info.value)
    with pytest.raises(RiccatiError) as info:
        solve_periodic_dre([[-1.0]], [[-1.0]], [[0.0]], 1.0, [[1.0]], n_grid=100)
    assert info.value.kind == "not_positive_definite"
    assert info.value.time is not None and 0.0 <= info.value.time <= 1.0
    assert "min eigenvalue -0.5" in str(info.value)


def test_no_convergence():
    """Newton needs two iterations on this problem (value iteration diverges): max_iter = 1 fails."""
    with pytest.raises(RiccatiError) as info:
        solve_periodic_dre([[1.0]], [[-1.0]], [[0.0]], 1.0, [[1.0]], n_grid=100, max_iter=1)
    assert info.value.kind == "no_convergence"
    assert "1 Newton iterations" in str(info.value)


def test_riccati_error_object():
    e = RiccatiError("finite_escape", "||P|| > 1e12", time=0.312, gamma=5000.0)
    assert isinstance(e, RuntimeError)
    assert str(e) == (
        "no bounded positive definite periodic solution for gamma = 5000: finite escape at t = 0.312 s (||P|| > 1e12)"
    )
    e2 = pickle.loads(pickle.dumps(e))
    assert (e2.kind, e2.time, e2.gamma, str(e2)) == (e.kind, e.time, e.gamma, str(e))
    with pytest.raises(ValueError):
        RiccatiError("oops")


def test_find_gamma_min_limits():
    """No control authority on an unstable mode: no gamma is feasible. No disturbance: every gamma
    is feasible down to the floor."""
    with pytest.raises(RiccatiError) as info:
        find_gamma_min([[1.0]], [[1.0]], [[0.0]], [[1.0]], 1.0, [[1.0]], 1e-2, gamma_ceiling=1e3, n_grid=50)
    assert "no feasible gamma up to 1000" in str(info.value)
    res = find_gamma_min(A, np.zeros((n, 1)), B2, C1, 1.0, J, 1e-2, gamma_floor=1e-3, n_grid=50)
    assert res.gamma_infeasible is None and not res.converged
    assert res.gamma_min == pytest.approx(1e-3)
    # a wrong initial bracket is repaired in both directions
    res = find_gamma_min(A, B1, B2, C1, 1.0, J, 1e-2, gamma_low=1e2, gamma_high=1e3, n_grid=50)
    res2 = find_gamma_min(A, B1, B2, C1, 1.0, J, 1e-2, gamma_low=1e-4, gamma_high=1e-3, n_grid=50)
    assert res.converged and res2.converged
    assert res.gamma_min == pytest.approx(res2.gamma_min, rel=2e-3)
    assert res.gamma_infeasible < res.gamma_min <= res.gamma_infeasible * (1 + 1e-3)
