"""Exact and published answers.

Sources and digits:

* Rimless wheel: closed form (McGeer 1990; Coleman, Chatterjee, Ruina 1997): the eigenvalue of the
  step-to-step map is cos^2(2 alpha) exactly; required here to <= 1e-10 relative error.

* Simplest walker at gamma = 0.009 (Garcia, Chatterjee, Ruina, Coleman, J. Biomech. Eng. 120, 1998).
  Garcia's public MATLAB code (the Ruina group's, "initial conditions gam=0.009 long step to 1e-10")
  gives theta* = 0.20031090049483, theta_dot* = -0.19983247291764 and the eigenvalues
  -0.19120868949940 +/- 0.55633363687106 i. That eigenvalue is a *forward-difference* estimate: the
  Jacobian of the stride function of (theta, theta_dot) (phi = 2 theta, phi_dot = (1 - cos 2 theta)
  theta_dot after heel strike) by forward differences with the step 1e-5 reproduces it to 1.8e-8
  (1.0e-8 at Garcia's fixed point) on our model (test below), while the exact Jacobian differs from it
  by 1.7e-3 (the map is strongly curved: central differences at 1e-5 are still 8e-7 off). So the
  published value is neither a different section (a smaller or larger state changes the spectrum by
  zeros only) nor a sign of a model error; it is case (b), a finite-difference value.
  Bhounsule (2014, "Numerical accuracy of two benchmark models of walking", DCDIS-B 21, 137-148) set
  out to replace such values by a Jacobian from the variational equations (his abstract: 12 digits);
  only his abstract could be read here, not his table, so no test is against his digits. His public
  code (simplestwalker.m, 2013: ode113 at 2.23e-13, J = Phi (G_x - G_x f h_x / h_x f), the product of
  ours in the other order, same eigenvalues) prints the fixed point
  [0.200310900563820, -0.199832473025474, 0.400621801127640, -0.015822999949030] (fsolve, TolFun 1e-12).
  The reference here is this project's arbitrary-precision computation, independent of hinfwalk
  (mpmath's Taylor-series integrator at 33 digits, heel strike by its root finder, Newton on the
  stride function, central differences with the step 1e-11: truncation ~1e-19; script in
  ``test_simplest_walker_reference_in_arbitrary_precision``, slow, needs mpmath):
  theta* = 0.20031090054424708936, theta_dot* = -0.19983247300495235454, step time 3.8824637528513741376,
  eigenvalues -0.190099841065888146 +/- 0.557598776682068270 i (|lambda| 0.589113...).
  Against it: our fixed point to 2.6e-14 / 4.4e-14, our eigenvalues to 1.4e-11 relative (10.8 digits);
  Garcia's fixed point is off by 4.9e-11 / 8.7e-11 (he states 1e-10), Bhounsule's printed one by
  2.0e-11 / 2.1e-11. A second independent check (scipy DOP853 at 1e-13, event polished by
  re-integration, central differences with two Richardson steps) agrees with it to 4e-12.
  The issue's acceptance ("eigenvalues to >= 9 digits of the published ones") cannot be met against
  Garcia's finite-difference digits: that comparison stays a strict xfail.

* Compass gait (Goswami, Thuilot, Espiau 1996, INRIA RR-2996 / IJRR 1998; m = 5, m_H = 10,
  a = b = 0.5, 3 degrees). Gravity only rescales time of a passive walker (t -> t sqrt(g)): the fixed
  point's angles and the Poincaré-map eigenvalues cannot depend on g, the rates scale by sqrt(g) (tested).
  The fixed point is compared with the commonly transcribed four-decimal vector (a third-party
  transcription, e.g. the angles 0.2187, -0.3234 in the compass-gait example of the public
  tinyrobotics repository; rates 0.3772, 1.0918, in magnitude; the primary table could not be read
  here, so its sign and order convention is not asserted, only the magnitudes per coordinate). With
  g = 9.8 all four agree within half a unit of the fourth decimal; with 9.81 the two rates do not
  (1.0924, 0.3774): the source's g is 9.8, the model's default. The report's eigenvalue moduli
  (its (3.44), as transcribed by a third party) 0.332, 0.332, 0.014 are not reproduced: ours are
  0.579952, 0.579952, 0.131573 per step (independent of g) and their squares 0.336345, 0.336345,
  0.017311 for the two-step map; forward differences of either map with steps 1e-4 ... 1e-2 never give
  0.332 and 0.014 together (at 1e-3 the two-step map gives 0.317, 0.015; at 1e-4 0.334, 0.017), so
  the difference is not a finite-difference error of a value of ours either; a strict xfail below.
"""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from hinfwalk.orbital import find_orbit, return_map
from hinfwalk.orbital.models import CompassGaitParameters, compass_gait, rimless_wheel, simplest_walker

GARCIA_THETA = 0.20031090049483
GARCIA_DTHETA = -0.19983247291764
GARCIA_FD_EIG = -0.19120868949940 + 0.55633363687106j  # forward differences, step 1e-5 (see the module)
REFERENCE_THETA = 0.20031090054424708936  # mpmath, 33 digits (see the module)
REFERENCE_DTHETA = -0.19983247300495235454
REFERENCE_STEP_TIME = 3.8824637528513741376
REFERENCE_EIG = -0.190099841065888146 + 0.557598776682068270j
TRANSCRIBED_COMPASS_ABS = (0.2187, 0.3234, 1.0918, 0.3772)  # |theta_st|, |theta_sw|, |rates| (4 decimals)
GOSWAMI_EIG_ABS = (0.332, 0.332, 0.014)


def test_rimless_wheel_eigenvalue_is_exact():
    sys, ex = rimless_wheel(alpha=np.pi / 8, slope=0.08, g_over_l=9.81)
    orb = find_orbit(sys, [ex.theta_plus, 1.2 * ex.omega_star])
    assert abs(orb.multipliers[0] - ex.eigenvalue) / ex.eigenvalue <= 1e-10
    assert abs(orb.x0[1] - ex.omega_star) / ex.omega_star <= 1e-10


@settings(max_examples=6, deadline=None)
@given(n_spokes=st.integers(6, 12), slope=st.floats(0.05, 0.2))
def test_rimless_wheel_eigenvalue_for_other_wheels(n_spokes, slope):
    """Wheels whose fixed point passes the vertical with at least 2 % of its post-impact kinetic energy.

    Towards the smallest slope on which the fixed point rolls over at all, the wheel creeps past the vertical,
    the step time grows without bound and so does the multiplier's sensitivity to the integration error
    (measured at the default tolerances, 8 spokes: relative error 1e-11 at 4 % of the energy left at the top,
    2e-10 at 0.27 %, 4e-4 at 1e-9 above the smallest slope): no fixed tolerance holds up to that boundary.
    """
    alpha = np.pi / n_spokes
    try:
        sys, ex = rimless_wheel(alpha=alpha, slope=min(slope, 0.9 * alpha), g_over_l=9.81)
    except ValueError:
        return  # the fixed point does not roll over the spoke on that slope
    # (omega at the vertical / omega after the impact)^2, from the energy of the pendulum phase
    energy_left = 1.0 - 2.0 * ex.g_over_l * (1.0 - np.cos(ex.theta_plus)) / ex.omega_star**2
    assume(energy_left >= 0.02)
    orb = find_orbit(sys, [ex.theta_plus, 1.1 * ex.omega_star])
    assert abs(orb.multipliers[0] - ex.eigenvalue) / ex.eigenvalue <= 1e-10


@pytest.fixture(scope="module")
def walker():
    sys = simplest_walker(0.009)
    return sys, find_orbit(sys, [0.2, -0.2, 0.4, -0.2 * (1 - np.cos(0.4))])


def _upper(lam):
    """The member of a complex-conjugate pair with positive imaginary part."""
    return lam if lam.imag > 0 else np.conj(lam)


def _post_impact(theta, dtheta):
    """The simplest walker's state just after heel strike from (theta, theta_dot)."""
    return np.array([theta, dtheta, 2 * theta, (1 - np.cos(2 * theta)) * dtheta])


def test_simplest_walker_fixed_point(walker):
    _, orb = walker
    assert abs(orb.x0[0] - REFERENCE_THETA) < 1e-12 and abs(orb.x0[1] - REFERENCE_DTHETA) < 1e-12
    assert abs(orb.period - REFERENCE_STEP_TIME) < 1e-10
    # Garcia's 14-digit values are good to the 1e-10 he states
    assert abs(orb.x0[0] - GARCIA_THETA) / GARCIA_THETA < 5e-10
    assert abs(orb.x0[1] - GARCIA_DTHETA) / abs(GARCIA_DTHETA) < 5e-10
    assert np.abs(orb.x0 - _post_impact(*orb.x0[:2])).max() < 1e-14  # on the heel-strike surface


def test_simplest_walker_eigenvalues_to_ten_digits(walker):
    _, orb = walker
    lam = _upper(orb.multipliers[0])
    assert abs(lam - REFERENCE_EIG) / abs(REFERENCE_EIG) < 1e-10
    assert abs(orb.multipliers[1] - np.conj(orb.multipliers[0])) < 1e-14
    assert abs(orb.multipliers[2]) < 1e-12  # the rank-2 heel strike: the third multiplier is zero
    loose = find_orbit(walker[0], orb.x0, rtol=1e-10, atol=1e-10)
    assert abs(loose.multipliers[0] - orb.multipliers[0]) < 1e-8


def test_garcias_eigenvalue_is_a_forward_difference_estimate(walker):
    """Garcia's method, forward differences with the step 1e-5 on (theta, theta_dot),
    applied to our model at his fixed point.
    """
    sys, _ = walker
    h = 1e-5
    x = np.array([GARCIA_THETA, GARCIA_DTHETA])

    def stride(v):
        return return_map(sys, _post_impact(*v), variational=False)[0][:2]

    p0 = stride(x)
    J = np.column_stack([(stride(x + h * e) - p0) / h for e in np.eye(2)])
    lam = _upper(np.linalg.eigvals(J)[0])
    assert abs(lam - GARCIA_FD_EIG) < 5e-8
    assert abs(GARCIA_FD_EIG - REFERENCE_EIG) > 1e-3  # while the finite-difference error itself is large


def _independent_stride(v, slope=0.009, tol=1e-13):
    """The simplest walker's stride function written again with scipy only (no hinfwalk code)."""

    def rhs(t, z):
        th, dth, ph, _ = z
        return [
            dth,
            np.sin(th - slope),
            z[3],
            np.sin(th - slope) + dth**2 * np.sin(ph) - np.cos(th - slope) * np.sin(ph),
        ]

    def heel(t, z):
        return z[2] - 2 * z[0]

    heel.direction = 1
    opts = dict(method="DOP853", rtol=tol, atol=1e-2 * tol)
    # past the start (on the surface) and the mid-stance scuffing first, then to the heel strike
    mid = solve_ivp(rhs, (0.0, 1.0), _post_impact(*v), **opts).y[:, -1]
    te = solve_ivp(rhs, (1.0, 10.0), mid, events=heel, **opts).t_events[0][0]
    end = lambda t: solve_ivp(rhs, (1.0, t), mid, **opts).y[:, -1]  # noqa: E731
    te = brentq(lambda t: heel(t, end(t)), te - 1e-6, te + 1e-6, xtol=1e-15, rtol=1e-15)
    th, dth = end(te)[:2]
    return np.array([-th, np.cos(2 * th) * dth])


def test_simplest_walker_against_an_independent_scipy_computation(walker):
    """Central differences (steps 4e-5, 2e-5, 1e-5) of an independently coded stride function, two Richardson steps."""
    _, orb = walker
    x = orb.x0[:2]
    assert np.abs(_independent_stride(x) - x).max() < 1e-12

    def central(h):
        return np.column_stack(
            [(_independent_stride(x + h * e) - _independent_stride(x - h * e)) / (2 * h) for e in np.eye(2)]
        )

    c4, c2, c1 = central(4e-5), central(2e-5), central(1e-5)
    # the error of central differences is c2 h^2 + c4 h^4 + ...: eliminate both terms
    J = (16 * (4 * c1 - c2) / 3 - (4 * c2 - c4) / 3) / 15
    lam = _upper(np.linalg.eigvals(J)[0])
    assert abs(lam - REFERENCE_EIG) / abs(REFERENCE_EIG) < 1e-10
    assert abs(lam - _upper(orb.multipliers[0])) / abs(lam) < 1e-10


@pytest.mark.xfail(
    strict=True,
    reason=(
        "Garcia 1998's eigenvalues -0.19120868949940 +/- 0.55633363687106 i are a forward-difference estimate "
        "(step 1e-5, reproduced to 1e-8 by test_garcias_eigenvalue_is_a_forward_difference_estimate) and lie 1.7e-3 "
        "from the exact ones (-0.190099841066 +/- 0.557598776682 i, 33-digit reference; ours agree to 1.4e-11); "
        "Bhounsule 2014's 12-digit table could not be read here"
    ),
)
def test_simplest_walker_eigenvalues_match_garcia_to_nine_digits(walker):
    _, orb = walker
    assert abs(_upper(orb.multipliers[0]) - GARCIA_FD_EIG) / abs(GARCIA_FD_EIG) < 5e-10


@pytest.mark.slow
def test_simplest_walker_reference_in_arbitrary_precision():
    """Recompute the reference (REFERENCE_*) with mpmath at 20 digits: one Newton step from Garcia's fixed point,
    then the Jacobian.
    """
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 20
    slope = mp.mpf(9) / 1000

    def flow(t, z):
        s = mp.sin(z[0] - slope)
        return [z[1], s, z[3], s + z[1] ** 2 * mp.sin(z[2]) - mp.cos(z[0] - slope) * mp.sin(z[2])]

    def stride(th, dth):
        sol = mp.odefun(flow, 0, [th, dth, 2 * th, (1 - mp.cos(2 * th)) * dth])
        te = mp.findroot(lambda t: sol(t)[2] - 2 * sol(t)[0], mp.mpf(REFERENCE_STEP_TIME))
        z = sol(te)
        return mp.matrix([-z[0], mp.cos(2 * z[0]) * z[1]]), te

    def jacobian(v, h):
        cols = []
        for j in range(2):
            e = mp.matrix([0, 0])
            e[j] = h
            cols.append((stride(*(v + e))[0] - stride(*(v - e))[0]) / (2 * h))
        return mp.matrix([[cols[0][0], cols[1][0]], [cols[0][1], cols[1][1]]])

    v = mp.matrix([mp.mpf(GARCIA_THETA), mp.mpf(GARCIA_DTHETA)])
    p, _ = stride(v[0], v[1])
    v = v - mp.lu_solve(jacobian(v, mp.mpf("1e-7")) - mp.eye(2), p - v)  # Newton from 1e-10 away: ~1e-19
    assert abs(float(v[0]) - REFERENCE_THETA) < 1e-15 and abs(float(v[1]) - REFERENCE_DTHETA) < 1e-15
    # central differences at 1e-8 in 20 digits: truncation ~1e-15, round-off ~1e-12
    lam = complex(mp.eig(jacobian(v, mp.mpf("1e-8")))[0][0])
    assert abs(_upper(lam) - REFERENCE_EIG) < 1e-11


@pytest.fixture(scope="module")
def compass():
    sys = compass_gait(np.radians(3.0))
    return find_orbit(sys, [-0.22, 0.32, 1.1, 0.38], t_max=3.0)


def test_compass_gait_fixed_point_matches_the_transcribed_digits(compass):
    orb = compass
    assert orb.spectral_radius < 1.0
    got = np.abs(orb.x0)
    assert np.abs(got - TRANSCRIBED_COMPASS_ABS).max() <= 5e-5 + 1e-12
    # the post-impact legs are 2 * 3 degrees apart in their tilt (the feet on the slope)
    assert abs(orb.x0[1] + orb.x0[0] - 2 * np.radians(3.0)) < 1e-12
    # with g = 9.81 the rates leave the transcribed digits: the source's g is 9.8
    o981 = find_orbit(compass_gait(np.radians(3.0), CompassGaitParameters(g=9.81)), orb.x0, t_max=3.0)
    assert np.abs(np.abs(o981.x0[2:]) - TRANSCRIBED_COMPASS_ABS[2:]).max() > 1e-4


def test_compass_gait_gravity_only_rescales_time(compass):
    """t -> t sqrt(g): same angles and eigenvalues, rates times sqrt(g'/g), step time over it."""
    orb = compass
    g, g2 = CompassGaitParameters().g, 9.81
    o2 = find_orbit(compass_gait(np.radians(3.0), CompassGaitParameters(g=g2)), orb.x0, t_max=3.0)
    r = np.sqrt(g2 / g)
    assert np.abs(o2.x0[:2] - orb.x0[:2]).max() < 1e-12
    assert np.abs(o2.x0[2:] - r * orb.x0[2:]).max() < 1e-11
    assert abs(o2.period * r - orb.period) < 1e-11
    assert np.abs(np.poly(o2.multipliers) - np.poly(orb.multipliers)).max() < 1e-9
    assert np.allclose(np.abs(orb.multipliers), [0.579952332466, 0.579952332466, 0.131572624077], atol=1e-8)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "RR-2996 (3.44) eigenvalue moduli 0.332, 0.332, 0.014 (third-party transcription) are neither the one-step "
        "map's (0.579952, 0.579952, 0.131573, independent of g) nor the two-step map's (0.336345, 0.336345, 0.017311) "
        "nor a forward-difference estimate of either; the primary text could not be read here"
    ),
)
def test_compass_gait_eigenvalues_match_rr2996(compass):
    J = compass.return_jacobian
    for M in (J, J @ J):
        got = np.sort(np.abs(np.linalg.eigvals(M)))[::-1][:3]
        if np.allclose(got, GOSWAMI_EIG_ABS, atol=5e-4):
            return
    raise AssertionError(f"one-step {np.abs(compass.multipliers)}, two-step {np.abs(compass.multipliers) ** 2}")
