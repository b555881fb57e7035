"""Kinematics and conventions of SPEC section 1."""

import numpy as np
import pytest

from hinfwalk.model import RELABEL


def test_upright_posture(model):
    q = np.array([np.pi / 2, 0, 0, 0, 0])
    p = model.points(q)
    assert np.allclose(p["stance_foot"], [0, 0])
    assert np.allclose(p["stance_knee"], [0, 0.4])
    assert np.allclose(p["hip"], [0, 0.8])
    assert np.allclose(p["torso_top"], [0, 0.8 + 0.625])
    assert np.allclose(p["swing_knee"], [0, 0.4])
    assert np.allclose(p["swing_foot"], [0, 0], atol=1e-15)
    assert model.swing_foot_height(q) == pytest.approx(0.0, abs=1e-15)


def test_phase_variable_is_the_foot_hip_angle(model):
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = np.array([np.pi / 2, 0, 0, 0, 0]) + rng.uniform(-0.5, 0.5, 5)
        hip = model.points(q)["hip"]
        theta = q[0] + q[1] / 2
        assert np.arctan2(hip[1], hip[0]) == pytest.approx(theta, abs=1e-12)


def test_positive_knee_angle_bends_the_knee_forward(model):
    # q2 > 0 moves the stance knee ahead of the foot-hip line (human-like knee).
    q = np.array([np.pi / 2 - 0.1, 0.2, 0, 0, 0])
    p = model.points(q)
    line = p["hip"] / np.linalg.norm(p["hip"])
    knee = p["stance_knee"]
    cross = line[0] * knee[1] - line[1] * knee[0]
    assert cross < 0  # knee is on the +x side of the foot->hip line


def test_relabeling_swaps_the_legs(model):
    rng = np.random.default_rng(1)
    q = np.array([1.8, 0.3, -0.1, 0.6, 0.4]) + rng.uniform(-0.05, 0.05, 5)
    qp = RELABEL @ q
    before = model.points(q)
    after = model.points(qp)
    # after relabeling, shift so the old swing foot is the origin
    shift = before["swing_foot"]
    assert np.allclose(after["hip"], before["hip"] - shift, atol=1e-12)
    assert np.allclose(after["stance_knee"], before["swing_knee"] - shift, atol=1e-12)
    assert np.allclose(after["swing_knee"], before["stance_knee"] - shift, atol=1e-12)
    assert np.allclose(after["swing_foot"], before["stance_foot"] - shift, atol=1e-12)
    assert np.allclose(after["torso_top"], before["torso_top"] - shift, atol=1e-12)
    assert np.allclose(RELABEL @ RELABEL, np.eye(5))


def test_point_velocities_are_time_derivatives(model):
    q = np.array([1.7, 0.2, -0.1, 0.5, 0.3])
    dq = np.array([-1.0, 0.5, 0.2, -0.4, 1.1])
    eps = 1e-6
    v = model.point_velocities(q, dq)
    pp, pm = model.points(q + eps * dq), model.points(q - eps * dq)
    for k in v:
        assert np.allclose(v[k], (pp[k] - pm[k]) / (2 * eps), atol=1e-8)
