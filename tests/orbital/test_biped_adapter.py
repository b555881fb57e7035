"""The biped pipeline as a client of the generic layer: RABBIT's gait as a HybridSystem gives the
pipeline's own transverse linearization, Riccati solution and closed-loop multipliers, through the
coordinate map L(tau) from the generic coordinates on the biped's phase sections to (I, eta, eta')."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from hinfwalk.control.config import DEFAULT_EPS, DEFAULT_GAMMA
from hinfwalk.control.state_feedback import design_state_feedback
from hinfwalk.gait import load
from hinfwalk.orbital import linearize_transverse
from hinfwalk.orbital.biped import biped_coordinate_map, biped_orbit, biped_phase, biped_system
from hinfwalk.riccati import solve_periodic_riccati
from hinfwalk.transverse import linearize


@pytest.fixture(scope="module")
def rabbit():
    gait = load("rabbit")
    sys = biped_system(gait)
    orb = biped_orbit(gait, sys, n_grid=1000)
    lin = linearize_transverse(sys, orb, section="phase", phase=biped_phase(gait))
    L = biped_coordinate_map(gait, lin)
    return gait, sys, orb, lin, L


def test_shooting_finds_the_gaits_orbit(rabbit):
    gait, _, orb, _, _ = rabbit
    q0, dq0 = gait.initial_state()
    assert abs(orb.period - gait.orbit().period) < 1e-10
    assert np.abs(orb.x0 - np.concatenate([q0, dq0])).max() < 1e-9


def test_transverse_linearization_is_the_pipelines_in_other_coordinates(rabbit):
    gait, _, _, lin, L = rabbit
    lb = linearize(gait.model, gait, n=len(lin.t))
    assert np.abs(lin.t - lb.t).max() < 1e-12
    Li = np.linalg.inv(L)
    dL = CubicSpline(lin.t, L, axis=0)(lin.t, 1)
    Ab = dL @ Li + L @ lin.A @ Li
    scale = np.abs(lb.A).max()
    assert np.abs(Ab - lb.A).max() < 1e-6 * scale  # the spline derivative of L at the two ends
    assert np.abs(Ab - lb.A)[5:-5].max() < 1e-8 * scale
    assert np.abs(L @ lin.B - lb.B2).max() < 1e-10 * np.abs(lb.B2).max()
    assert np.abs(L @ lin.Bw - lb.B1).max() < 1e-10 * np.abs(lb.B1).max()
    assert np.abs(L[0] @ lin.F @ Li[-1] - lb.F).max() < 1e-10 * np.abs(lb.F).max()


def test_riccati_solution_and_closed_loop_are_the_pipelines(rabbit):
    """P = L^T P_b L solves (16) in the generic coordinates, with Q and W carried over; K = K_b L."""
    gait, _, _, lin, L = rabbit
    sf = design_state_feedback(gait.model, gait)
    lb = sf.linearization
    Pb = sf.riccati
    eps = DEFAULT_EPS
    C1 = (
        np.concatenate(
            [
                np.broadcast_to(lb.C1, (len(lin.t),) + lb.C1.shape),
                np.broadcast_to(np.sqrt(eps) * np.eye(lin.n), (len(lin.t), lin.n, lin.n)),
            ],
            axis=1,
        )
        @ L
    )
    W = L[-1].T @ (eps * np.eye(lin.n)) @ L[-1]
    P = solve_periodic_riccati(
        lin.sampled("A"),
        lin.sampled("Bw"),
        lin.sampled("B"),
        (lin.t, C1),
        lin.period,
        lin.F,
        DEFAULT_GAMMA,
        0.0,
        jump_weight=W,
        grid=lin.t,
    )
    Pb_grid = Pb.P_at(np.clip(lin.t, 0, lin.period * (1 - 1e-15)))
    Pb_grid[-1] = Pb.P[-1]
    mapped = np.einsum("kia,kij,kjb->kab", L, Pb_grid, L)
    rel = np.abs(P.P - mapped).max() / np.abs(mapped).max()
    assert rel < 1e-5
    # the pipeline's gain, carried to the generic coordinates, gives the same closed-loop multipliers
    Kb = np.einsum("kji,kjl->kil", lb.B2, Pb_grid)
    mult = lin.multipliers(Kb @ L)
    ref = np.linalg.eigvals(Pb.monodromy)
    assert np.allclose(np.sort(np.abs(mult)), np.sort(np.abs(ref)), atol=1e-5)
    assert np.abs(mult).max() < 1.0
