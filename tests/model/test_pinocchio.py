"""The model against Pinocchio (an independent rigid-body library), to 1e-10."""

import numpy as np
import pytest

from hinfwalk.model import rabbit

pin = pytest.importorskip("pinocchio")


def pinocchio_biped(params):
    """RABBIT as a Pinocchio kinematic tree rooted at the stance foot, in the xy plane."""
    p = params
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, -p.gravity, 0.0]), np.zeros(3))

    def body(mass, com_x, izz):
        return pin.Inertia(mass, np.array([com_x, 0.0, 0.0]), np.diag([izz, izz, izz]))

    def place(x):
        return pin.SE3(np.eye(3), np.array([x, 0.0, 0.0]))

    down = pin.JointModelRevoluteUnaligned(np.array([0.0, 0.0, -1.0]))
    # link frames: local +x along the link direction of SPEC section 1
    j1 = model.addJoint(0, pin.JointModelRZ(), place(0.0), "stance_ankle")  # q1 = absolute tibia angle
    model.appendBodyToJoint(j1, body(p.tibia_mass, p.tibia_length - p.tibia_com, p.tibia_inertia), pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRZ(), place(p.tibia_length), "stance_knee")
    model.appendBodyToJoint(j2, body(p.femur_mass, p.femur_length - p.femur_com, p.femur_inertia), pin.SE3.Identity())
    j3 = model.addJoint(j2, pin.JointModelRZ(), place(p.femur_length), "stance_hip")
    model.appendBodyToJoint(j3, body(p.torso_mass, p.torso_com, p.torso_inertia), pin.SE3.Identity())
    j4 = model.addJoint(j3, down, place(0.0), "swing_hip")  # a_f,sw = a_T - q4
    model.appendBodyToJoint(j4, body(p.femur_mass, -p.femur_com, p.femur_inertia), pin.SE3.Identity())
    j5 = model.addJoint(j4, down, place(-p.femur_length), "swing_knee")  # a_t,sw = a_f,sw - q5
    model.appendBodyToJoint(j5, body(p.tibia_mass, -p.tibia_com, p.tibia_inertia), pin.SE3.Identity())
    model.addFrame(pin.Frame("swing_foot", j5, 0, place(-p.tibia_length), pin.FrameType.OP_FRAME))
    model.armature = np.array([0.0] + [p.reflected_rotor_inertia] * 4)
    return model


@pytest.mark.parametrize("rotor", [True, False])
def test_D_G_H_agree_with_pinocchio(rotor):
    m = rabbit(rotor_inertia=rotor)
    pm = pinocchio_biped(m.params)
    data = pm.createData()
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 5)
        dq = rng.uniform(-8, 8, 5)
        M = pin.crba(pm, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        G = pin.computeGeneralizedGravity(pm, data, q)
        H = pin.rnea(pm, data, q, dq, np.zeros(5))
        assert np.abs(M - m.D(q)).max() < 1e-10
        assert np.abs(G - m.G(q)).max() < 1e-10
        assert np.abs(H - m.H(q, dq)).max() < 1e-10


def test_swing_foot_position_agrees_with_pinocchio(model):
    pm = pinocchio_biped(model.params)
    data = pm.createData()
    fid = pm.getFrameId("swing_foot")
    rng = np.random.default_rng(12)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 5)
        pin.framesForwardKinematics(pm, data, q)
        assert np.allclose(data.oMf[fid].translation[:2], model.points(q)["swing_foot"], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Every shipped robot, Pinocchio built from its description (the stance-rooted tree)
# ---------------------------------------------------------------------------------------------
def pinocchio_from_description(m):
    """A Pinocchio model of ``m``'s description rooted at the stance foot (frames F_k at the absolute angles a_k).

    F_k has its origin at the joint that enters link k (the stance foot for k = 0) and its x axis
    at a_k = (T q)_k; the description frame of link k is F_k rotated by c_k (``topology.units``).
    Only the conventions (which joint, which sign) come from the model; the dynamics are Pinocchio's.
    """
    d, topo = m.description, m.topology
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, -d.gravity, 0.0]), np.zeros(3))
    foot = complex(*d.legs.foot)
    L = len(d.legs.left)

    def joint_of_lower(k):  # the desc joint origin of the link below (upward stance links)
        lk = d.link(topo.link_names[k - 1])
        o = lk.joint.origin if lk.joint.origin is not None else (d.link(lk.parent).length, 0.0)
        return complex(*o)

    def local(k, r):
        r = complex(*r) if not isinstance(r, complex) else r
        if k == 0:
            v = topo.units[0] * (r - foot)
        elif k <= L:
            v = topo.units[k] * (r - joint_of_lower(k))
        else:
            v = topo.units[k] * r
        return np.array([v.real, v.imag, 0.0])

    def place(v):
        return pin.SE3(np.eye(3), v)

    ids = []
    for k, name in enumerate(topo.link_names):
        axis = (
            pin.JointModelRZ()
            if k == 0 or topo.sign[k] > 0
            else pin.JointModelRevoluteUnaligned(np.array([0.0, 0.0, -1.0]))
        )
        if k == 0:
            parent, t = 0, np.zeros(3)
        elif k <= L:
            parent, t = ids[k - 1], local(k - 1, 0j)
        else:
            lk = d.link(name)
            o = lk.joint.origin if lk.joint.origin is not None else (d.link(lk.parent).length, 0.0)
            parent, t = ids[topo.parent[k]], local(topo.parent[k], complex(*o))
        jid = model.addJoint(parent, axis, place(t), f"j{k}")
        lk = d.link(name)
        model.appendBodyToJoint(
            jid, pin.Inertia(lk.mass, local(k, tuple(lk.com)), np.diag([lk.inertia] * 3)), pin.SE3.Identity()
        )
        ids.append(jid)
    k_sw = topo.link_names.index(d.legs.right[-1])
    model.addFrame(pin.Frame("swing_foot", ids[k_sw], 0, place(local(k_sw, foot)), pin.FrameType.OP_FRAME))
    model.armature = topo.rotor.copy()
    return model


def test_every_robot_agrees_with_pinocchio(robot):
    m = robot
    pm = pinocchio_from_description(m)
    data = pm.createData()
    fid = pm.getFrameId("swing_foot")
    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(40):
        q, dq = rng.uniform(-np.pi, np.pi, m.n), rng.uniform(-8, 8, m.n)
        M = pin.crba(pm, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        G = pin.computeGeneralizedGravity(pm, data, q)
        H = pin.rnea(pm, data, q, dq, np.zeros(m.n))
        worst = max(worst, np.abs(M - m.D(q)).max(), np.abs(G - m.G(q)).max(), np.abs(H - m.H(q, dq)).max())
        pin.framesForwardKinematics(pm, data, q)
        assert np.allclose(data.oMf[fid].translation[:2], m.points(q)["swing_foot"], atol=1e-12)
    assert worst < 1e-10
