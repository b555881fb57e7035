"""Robot descriptions: RABBIT unchanged, round trips, digests, and bad descriptions with field-named errors."""

import copy
import tomllib

import casadi as ca
import numpy as np
import pytest
from _legacy_rabbit import legacy_functions

from hinfwalk.model import (
    BipedParameters,
    DescriptionError,
    PlanarBiped,
    RobotDescription,
    description_from_parameters,
    list_robots,
    load,
    load_description,
    rabbit,
)
from hinfwalk.model.description import robot_path

_FUNCTIONS = {
    "D": ("q",),
    "C": ("q", "dq"),
    "G": ("q",),
    "H": ("q", "dq"),
    "forward_dynamics": ("q", "dq", "tau", "w"),
    "points": ("q",),
    "point_velocities": ("q", "dq"),
    "swing_foot": ("q",),
    "impact": ("q", "dq"),
    "ground_reaction": ("q", "dq", "ddq", "we"),
    "hip_jacobian_e": ("q",),
    "energy": ("q", "dq"),
    "extended_inertia": ("q",),
    "swing_foot_jacobian_e": ("q",),
}


@pytest.mark.parametrize("rotor", [True, False])
def test_rabbit_from_its_description_equals_todays_model(rotor):
    """Every CasADi function of load("rabbit") and of PlanarBiped(BipedParameters) against the frozen pre-generic
    derivation.
    """
    old = legacy_functions(BipedParameters(use_rotor_inertia=rotor))
    models = [
        load("rabbit", rotor_inertia=rotor),
        rabbit(rotor_inertia=rotor),
        PlanarBiped(BipedParameters(use_rotor_inertia=rotor)),
    ]
    legacy_form = PlanarBiped(BipedParameters(use_rotor_inertia=rotor), trig="differences")
    rng = np.random.default_rng(0)
    worst = 0.0
    worst_legacy_form = 0.0
    for _ in range(100):
        v = {
            "q": rng.uniform(-3, 3, 5),
            "dq": rng.uniform(-6, 6, 5),
            "ddq": rng.uniform(-6, 6, 5),
            "tau": rng.normal(size=4),
            "w": rng.normal(size=5),
            "we": rng.normal(size=7),
        }
        for name, args in _FUNCTIONS.items():
            ref = old[name](*[v[a] for a in args])
            ref = ref if isinstance(ref, (list, tuple)) else [ref]
            for m in models:
                out = getattr(m.casadi, name)(*[v[a] for a in args])
                out = out if isinstance(out, (list, tuple)) else [out]
                for a, b in zip(out, ref):
                    worst = max(worst, float(np.abs(np.array(a) - np.array(b)).max()))
            out = getattr(legacy_form.casadi, name)(*[v[a] for a in args])
            out = out if isinstance(out, (list, tuple)) else [out]
            for a, b in zip(out, ref):
                worst_legacy_form = max(worst_legacy_form, float(np.abs(np.array(a) - np.array(b)).max()))
    assert worst <= 1e-11  # trig="products" (the default): the addition formulas, equal to rounding
    assert worst_legacy_form == 0.0  # trig="differences": term for term the pre-generic expressions, bit for bit
    m = models[0]
    assert m.point_names == ("stance_foot", "stance_knee", "hip", "torso_top", "swing_knee", "swing_foot")
    assert m.coordinate_labels == (
        "q1 stance tibia",
        "q2 stance knee",
        "q3 stance hip",
        "q4 swing hip",
        "q5 swing knee",
    )
    assert m.torque_labels == ("stance knee", "stance hip", "swing hip", "swing knee")
    assert m.fall_points == ("stance_knee", "swing_knee", "torso_top")
    assert np.array_equal(m.phase_row, [1.0, 0.5, 0.0, 0.0, 0.0])
    assert np.array_equal(m.torque_relabel, np.fliplr(np.eye(4)))
    assert m.scuffing == "fall" and m.strike_min_x == 0.0
    assert m.torque_limit == 150.0 and m.friction_coefficient == 0.6 and m.gravity == 9.81
    assert m.params == BipedParameters(use_rotor_inertia=rotor)


def test_constants_and_compatibility():
    from hinfwalk.model import INPUT_MATRIX, POINT_NAMES, RELABEL

    m = load("rabbit")
    assert np.array_equal(m.relabel, RELABEL) and np.array_equal(m.B, INPUT_MATRIX) and m.point_names == POINT_NAMES
    assert m is load("rabbit")  # cached by digest
    assert rabbit().digest == m.digest == description_from_parameters(BipedParameters()).digest()
    heavy = PlanarBiped(BipedParameters(torso_mass=20.0))
    assert heavy.params.torso_mass == 20.0 and heavy.total_mass == pytest.approx(40.0)
    with pytest.raises(AttributeError, match="params"):
        _ = load("three_link").params
    with pytest.raises(TypeError):
        PlanarBiped(3.0)


def test_to_dict_from_dict_and_digest(robot):
    d = robot.description
    again = RobotDescription.from_dict(d.to_dict())
    assert again == d and again.digest() == d.digest()
    # title and source do not change the digest; a number does
    assert d.model_copy(update={"title": "x", "source": "y"}).digest() == d.digest()
    data = d.to_dict()
    data["links"][0]["mass"] *= 1.01
    assert RobotDescription.from_dict(data).digest() != d.digest()
    assert d.with_rotor_inertia(not d.rotor_inertia).digest() != d.digest()
    assert load(d.name).digest == d.digest()


def test_three_link_merged_torso_equals_the_point_masses():
    """The book's point masses (legs at r/2, M_H at the hip, M_T at L) give the same D and G as the merged torso
    link.
    """
    m = load("three_link")
    r, mm, MH, MT, L, g = 1.0, 5.0, 15.0, 10.0, 0.5, 9.8
    q = ca.SX.sym("q", 3)
    a_st, a_T = q[0], q[0] + q[1]
    a_sw = a_T - q[2]  # the swing leg's foot -> hip direction (q3 = a_T - a_sw)
    e = lambda a: ca.vertcat(ca.cos(a), ca.sin(a))  # noqa: E731
    hip = r * e(a_st)
    masses = [(mm, r / 2 * e(a_st)), (MH, hip), (MT, hip + L * e(a_T)), (mm, hip - r / 2 * e(a_sw))]
    D = sum(mk * ca.jacobian(p, q).T @ ca.jacobian(p, q) for mk, p in masses)
    V = sum(mk * g * p[1] for mk, p in masses)
    f = ca.Function("f", [q], [D, ca.gradient(V, q)])
    rng = np.random.default_rng(0)
    for _ in range(20):
        qq = rng.uniform(-np.pi, np.pi, 3)
        Dr, Gr = (np.array(x) for x in f(qq))
        assert np.abs(Dr - m.D(qq)).max() < 1e-12
        assert np.abs(Gr.ravel() - m.G(qq)).max() < 1e-12


def test_list_and_paths():
    assert set(list_robots()) == {"rabbit", "three_link", "five_link_2003"}
    for name in list_robots():
        d = load_description(robot_path(name))
        assert d.name == name and d.source
    with pytest.raises(ValueError, match="unknown robot 'ostrich'"):
        load("ostrich")


def _rabbit_dict():
    return tomllib.loads(robot_path("rabbit").read_text())


def _set(d, path, value):
    cur = d
    for p in path[:-1]:
        cur = cur[p]
    if value is _DEL:
        del cur[path[-1]]
    else:
        cur[path[-1]] = value


_DEL = object()


@pytest.mark.parametrize(
    "edit, field, words",
    [
        ((("links", 1, "joint", "axis"), [1, 0, 0]), "links[1].joint.axis", "non-planar joint"),
        ((("links", 2, "joint", "type"), "prismatic"), "links[2].joint.type", "only 'revolute'"),
        ((("links", 1, "parent"), "left_tibia"), "links[1].parent", "kinematic loop"),
        ((("links", 2, "mass"), 0.0), "links[2].mass", "greater than 0"),
        ((("links", 3, "inertia"), -0.1), "links[3].inertia", "greater than or equal to 0"),
        ((("legs", "foot"), _DEL), "legs.foot", "missing"),
        ((("legs",), _DEL), "legs", "missing"),
        ((("links", 4, "parent"), "right_thigh"), "links[4].parent", "unknown parent 'right_thigh'"),
        ((("phase",), {"kind": "row", "row": [0.0, 1.0, 0.0, 0.0, 0.0]}), "phase.row", "not monotone along a gait"),
        ((("phase",), {"kind": "row", "row": [1.0, 1.0, 1.0, 0.0, 0.0]}), "phase.row", "not monotone along a gait"),
        ((("phase",), {"kind": "row", "row": [1.0, 0.5]}), "phase.row", "n = 5 entries"),
        ((("links", 3, "mass"), 7.0), "links[3].mass", "legs must be identical"),
        (
            [(("links", 2, "length"), 0.45), (("links", 4, "length"), 0.45), (("legs", "foot"), [0.45, 0.0])],
            "phase.kind",
            "not linear in q",
        ),
        ((("contact", "fall_points"), ["stance_knee", "elbow"]), "contact.fall_points[1]", "unknown point 'elbow'"),
        ((("links", 0, "name"), "left_femur"), "links[1].name", "duplicate link name"),
        ((("legs", "left"), ["left_tibia", "left_femur"]), "legs.left[0]", "child of the torso"),
        ((("points", 0, "link"), "tail"), "points[0].link", "unknown link 'tail'"),
        ((("links", 1, "joint", "rotor_inertia"), -1.0), "links[1].joint.rotor_inertia", "greater than or equal to 0"),
        ((("contact", "scuffing"), "sometimes"), "contact.scuffing", "'fall' or 'ignored'"),
        ((("links", 0, "com"), [0.24]), "links[0].com", ""),
        ((("gravity",), -9.81), "gravity", "greater than 0"),
        ((("links", 0, "colour"), "red"), "links[0].colour", "Extra inputs"),
    ],
)
def test_bad_descriptions_name_the_field(edit, field, words):
    data = _rabbit_dict()
    for path, value in edit if isinstance(edit, list) else [edit]:
        _set(data, path, copy.deepcopy(value) if value is not _DEL else value)
    with pytest.raises(DescriptionError) as err:
        RobotDescription.from_dict(data)
    msg = str(err.value)
    assert field in msg, msg
    assert words in msg, msg


def test_bad_file_names_the_file_and_field(tmp_path):
    text = robot_path("rabbit").read_text().replace("mass = 3.2", "mass = -3.2", 1)
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(DescriptionError, match=r"bad\.toml: links\[2\]\.mass: Input should be greater than 0"):
        load(p)
    p.write_text("name = [")
    with pytest.raises(DescriptionError, match="not valid TOML"):
        load(p)


def test_perturbed_is_the_runners_plant_mismatch_for_rabbit():
    """RobotDescription.perturbed equals today's [plant] mismatch on BipedParameters (torso mass,
    femur/tibia lengths and CoMs).
    """
    p = BipedParameters()
    e, k = 0.2, 1 + 0.05
    params = p.as_dict()
    params["torso_mass"] = p.torso_mass * (1 + e)
    for key in ("femur_length", "tibia_length", "femur_com", "tibia_com"):
        params[key] = params[key] * k
    today = description_from_parameters(BipedParameters(**params))
    assert load("rabbit").description.perturbed(torso_mass_factor=1 + e, leg_length_factor=k).digest() == today.digest()
    three = load("three_link").description.perturbed(leg_length_factor=1.1)
    assert load(three).leg_length == pytest.approx(1.1)
    with pytest.raises(DescriptionError, match="leg_length_factor"):
        load("rabbit").description.perturbed(leg_length_factor=0.0)
