"""Planar URDF import (yourdfpy) and export: RABBIT's URDF equals its TOML, round trips, unsupported elements."""

import re

import numpy as np
import pytest

from hinfwalk.model import load
from hinfwalk.model.description import robot_path
from hinfwalk.model.urdf import URDFError, from_urdf, to_urdf


def test_rabbit_urdf_written_by_the_project_is_the_toml():
    shipped = robot_path("rabbit.urdf").read_text()
    toml = load("rabbit")
    assert shipped == to_urdf(toml.description)  # regenerate with to_urdf if the description changes
    m = load(robot_path("rabbit.urdf"))
    assert m.description == toml.description and m.digest == toml.digest
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, dq = rng.uniform(-3, 3, 5), rng.uniform(-5, 5, 5)
        assert np.abs(m.D(q) - toml.D(q)).max() <= 1e-12
        assert np.abs(m.H(q, dq) - toml.H(q, dq)).max() <= 1e-12
        assert np.abs(m.extended_inertia(q) - toml.extended_inertia(q)).max() <= 1e-12


def test_a_plain_urdf_gets_rabbits_values_from_the_defaults():
    """Without the hinfwalk extension: legs from the foot frames, actuation and rotors from the transmissions,
    effort limits.
    """
    plain = re.sub(r"\s*<hinfwalk:biped [^>]*/>", "", robot_path("rabbit.urdf").read_text())
    d = from_urdf(plain)
    assert d.digest() == load("rabbit").description.digest()


def _xz_plane(text: str) -> str:
    """The same robot written in the x-z plane (joints about y, z up)."""
    text = re.sub(r'xyz="([^ "]+) ([^ "]+) 0"', r'xyz="\1 0 \2"', text)
    text = re.sub(r'rpy="0 0 ([^"]+)"', lambda m: f'rpy="0 {-float(m.group(1))!r} 0"', text)
    text = re.sub(r'<axis xyz="0 0 (-?1)"/>', lambda m: f'<axis xyz="0 {-int(m.group(1))} 0"/>', text)
    return text


def test_a_urdf_in_the_x_z_plane_loads_to_the_same_model():
    d = from_urdf(_xz_plane(robot_path("rabbit.urdf").read_text()))
    m, ref = load(d), load("rabbit")
    rng = np.random.default_rng(1)
    for _ in range(10):
        q, dq = rng.uniform(-3, 3, 5), rng.uniform(-5, 5, 5)
        assert np.abs(m.D(q) - ref.D(q)).max() <= 1e-12 and np.abs(m.H(q, dq) - ref.H(q, dq)).max() <= 1e-12


def test_round_trip_of_every_robot(robot):
    d = robot.description
    assert from_urdf(to_urdf(d)) == d


def test_fixed_masses_are_merged_exactly():
    """The three-link torso as a massless torso link carrying the hip and torso point masses on fixed joints."""
    text = to_urdf(load("three_link").description)
    text = text.replace(
        '<link name="torso">\n    <inertial>\n      <origin xyz="0.2 0.0 0" rpy="0 0 0"/>\n      <mass '
        'value="25.0"/>\n      <inertia ixx="1.5" ixy="0" ixz="0" iyy="1.5" iyz="0" izz="1.5"/>\n    </inertial>\n  '
        "</link>",
        '<link name="torso"/>\n  <link name="hip_mass"><inertial><origin xyz="0 0 0"/><mass value="15"/><inertia '
        'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>\n  <joint name="hip_mass_j" '
        'type="fixed"><parent link="torso"/><child link="hip_mass"/><origin xyz="0 0 0"/></joint>\n  <link '
        'name="torso_mass"><inertial><origin xyz="0 0 0"/><mass value="10"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" '
        'iyz="0" izz="0"/></inertial></link>\n  <joint name="torso_mass_j" type="fixed"><parent link="torso"/><child '
        'link="torso_mass"/><origin xyz="0.5 0 0"/></joint>',
    )
    d = from_urdf(text)
    torso = d.link("torso")
    assert (
        torso.mass == 25.0
        and torso.com == pytest.approx((0.2, 0.0), abs=1e-15)
        and torso.inertia == pytest.approx(1.5, abs=1e-14)
    )


@pytest.mark.parametrize(
    "old, new, words",
    [
        (
            '<joint name="left_knee" type="continuous">',
            '<joint name="left_knee" type="prismatic">',
            "joint 'left_knee': type 'prismatic' is not supported",
        ),
        (
            '<joint name="left_hip" type="continuous">',
            '<joint name="left_hip" type="floating">',
            "joint 'left_hip': type 'floating'",
        ),
        ('<axis xyz="0 0 -1"/>', '<axis xyz="1 0 0"/>', "joint 'left_hip': axis [1.0, 0.0, 0.0] is not the normal"),
        (
            '<origin xyz="0.4 0.0 0" rpy="0 0 0.0"/>',
            '<origin xyz="0.4 0.0 0.1" rpy="0 0 0.0"/>',
            "joint 'left_knee': origin out of the plane",
        ),
        (
            '<origin xyz="0.4 0.0 0" rpy="0 0 0.0"/>',
            '<origin xyz="0.4 0.0 0" rpy="0.3 0 0.0"/>',
            "joint 'left_knee': rotation out of the plane",
        ),
        (
            '<axis xyz="0 0 -1"/>\n    <limit',
            '<axis xyz="0 0 -1"/>\n    <mimic joint="right_hip"/>\n    <limit',
            "joint 'left_hip': <mimic> is not supported",
        ),
        (
            '<axis xyz="0 0 -1"/>\n    <limit',
            '<axis xyz="0 0 -1"/>\n    <dynamics damping="0.5"/>\n    <limit',
            "joint 'left_hip': <dynamics damping/friction>",
        ),
        (
            '<inertia ixx="0.47" ixy="0" ixz="0"',
            '<inertia ixx="0.47" ixy="0" ixz="0.1"',
            "<inertia>: products coupling the plane",
        ),
    ],
)
def test_unsupported_elements_are_named(old, new, words):
    text = robot_path("rabbit.urdf").read_text()
    assert old in text
    with pytest.raises(URDFError) as err:
        from_urdf(text.replace(old, new, 1))
    assert words in str(err.value), str(err.value)


def test_a_massless_link_in_a_urdf_names_the_field():
    text = robot_path("rabbit.urdf").read_text().replace('<mass value="3.2"/>', '<mass value="0"/>', 1)
    with pytest.raises(Exception, match=r"links\[2\]\.mass"):
        from_urdf(text)
