"""The simulator's compiled-chunk key: a warm simulator loads its library without building the CasADi graph.

The key (``Simulator._chunk_key``) is a digest of the simulator's whole state before the graph is built; every
input of the generated code must change it (a stale key would load wrong code), what is an input of the compiled
chunk (the terrain's slopes) must not, and the library it finds must give the very numbers of the cold path.
"""

from __future__ import annotations

import copy
import functools
import json

import casadi as ca
import numpy as np
import pytest

from hinfwalk import _casadi
from hinfwalk.control import ConstantTorque, HZDController, ZeroTorque
from hinfwalk.gait import load
from hinfwalk.model import load as load_model
from hinfwalk.sim import FlatGround, HipForce, IMUSensor, JointSensor, SimOptions, SlopeSequence
from hinfwalk.sim import simulator as simulator_module
from hinfwalk.sim.simulator import Simulator


class _Returns:
    """A callable returning a constant (an object, not a function of this file: see ``key_of``)."""

    def __init__(self, value):
        self.value = value

    def __call__(self, *args):
        return self.value


@pytest.fixture(scope="module")
def gait():
    return load("rabbit")


@pytest.fixture(scope="module")
def hzd(gait):
    return HZDController(gait.model, gait)


@pytest.fixture()
def key_of(monkeypatch):
    """``key_of(model, controller, **settings)``: the key a Simulator computes before building, without building."""
    keys = []

    def record(self, keys):
        keys.append(self._chunk_key())

    # a partialmethod, not a function of this file: a method a script replaced with its own function makes the
    # key None (test_a_monkeypatched_method_or_function_gives_no_key), and here the key itself is under test
    monkeypatch.setattr(Simulator, "_build", functools.partialmethod(record, keys))

    def key(model, controller, **settings):
        Simulator(model, controller, **settings)
        return keys[-1]

    return key


def test_every_input_of_the_generated_code_changes_the_key(gait, hzd, key_of, monkeypatch):
    m = gait.model
    base = key_of(m, hzd)
    assert base is not None and base == key_of(m, HZDController(m, gait))  # a fresh equal controller: the same key
    variants = {
        "robot description": key_of(
            load_model(m.description.perturbed(torso_mass_factor=1.01)), HZDController(m, gait)
        ),
        "rotor inertia": key_of(load_model(m.description, rotor_inertia=False), hzd),
        "controller gain": key_of(m, HZDController(m, gait, kp=401.0)),
        "controller blend": key_of(m, HZDController(m, gait, blend=0.5)),
        "controller type": key_of(m, ZeroTorque()),
        "sensor noise": key_of(m, hzd, sensor=JointSensor(velocities=True, position_noise=1e-3)),
        "disturbance": key_of(m, hzd, disturbance=HipForce((5.0, 0.0))),
        "disturbance magnitude": key_of(m, hzd, disturbance=HipForce((5.0, 1e-9))),  # conservative
        "sample time": key_of(m, hzd, sample_time=2e-3),
        "rtol": key_of(m, hzd, options=SimOptions(rtol=1e-8)),
        "chunk": key_of(m, hzd, options=SimOptions(chunk=32)),
        "substep": key_of(m, hzd, options=SimOptions(max_substep=5e-4)),
        "friction": key_of(m, hzd, options=SimOptions(friction_coefficient=0.5)),
        "section": key_of(m, hzd, options=SimOptions(section=1.6)),
        "mode": key_of(m, hzd, mode="continuous"),
    }
    with monkeypatch.context() as mp:
        mp.setattr("hinfwalk._store.source_digest", _Returns("another version of the sources"))
        variants["package sources"] = key_of(m, hzd)
    with monkeypatch.context() as mp:
        mp.setattr(ca, "__version__", "0.0.0")
        variants["CasADi version"] = key_of(m, hzd)
    with monkeypatch.context() as mp:
        mp.setattr(simulator_module, "_CHUNK_KEY_VERSION", "another scheme")
        variants["key scheme"] = key_of(m, hzd)
    for name, key in variants.items():
        assert key is not None and key != base, name
    assert len(set(variants.values())) == len(variants)


def test_the_terrain_is_an_input_of_the_chunk_not_of_the_key(gait, hzd, key_of):
    m = gait.model
    assert key_of(m, hzd, terrain=FlatGround()) == key_of(m, hzd, terrain=SlopeSequence([-5.0, 3.0]))


def test_a_design_table_changed_by_one_ulp_changes_the_key(key_of):
    """The gain tables of an output feedback (the interpolant is derived from them) are part of the key."""
    import hinfwalk as hw

    gait = hw.load_gait("three_link")
    ctrl = hw.controller(gait, "hinf_output_feedback")
    base = key_of(gait.model, ctrl)
    other = hw.controller(gait, "hinf_output_feedback")
    assert other is not ctrl and key_of(gait.model, other) == base
    g, t, tables, name = other.schedule._source
    tables = {k: np.array(v, copy=True) for k, v in tables.items()}
    flat = tables[next(iter(tables))].reshape(-1)
    flat[flat.size // 2] = np.nextafter(flat[flat.size // 2], np.inf)
    other.schedule._source = (g, t, tables, name)
    assert key_of(gait.model, other) != base
    third = hw.controller(gait, "hinf_output_feedback")
    third.design = copy.deepcopy(third.design)
    third.design.P.P[10, 1, 1] = np.nextafter(third.design.P.P[10, 1, 1], np.inf)
    assert key_of(gait.model, third) != base


def test_a_controller_defined_outside_hinfwalk_has_no_key(gait, key_of):
    class Mine(ConstantTorque):  # its code is not in the package's source digest
        pass

    assert key_of(gait.model, Mine(np.zeros(4))) is None
    assert key_of(gait.model, ConstantTorque(np.zeros(4))) is not None


def test_the_warm_path_loads_the_cold_paths_library_and_gives_the_same_run(gait, hzd, monkeypatch, tmp_path):
    log = tmp_path / "compile.jsonl"
    monkeypatch.setenv("HINFWALK_COMPILE_LOG", str(log))
    q0, dq0 = gait.deviated_initial_state(0.05)
    dist = HipForce((5.0, 0.0))
    with monkeypatch.context() as mp:
        mp.setattr(simulator_module, "load_compiled", _Returns(None))  # the cold path: the graph is built
        cold = Simulator(gait.model, HZDController(gait.model, gait), disturbance=dist)
    with monkeypatch.context() as mp:

        def no_graph(self):
            raise AssertionError("the warm path built the controller's graph")

        # (a partialmethod: a function of this file in its place would make the key None, the cold path)
        mp.setattr(HZDController, "casadi_update", functools.partialmethod(no_graph))
        warm = Simulator(gait.model, HZDController(gait.model, gait), disturbance=dist)
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["alias"] for r in records] == [False, True]
    assert records[0]["digest"] == records[1]["digest"]  # the same library
    a, b = cold.run(q0, dq0, steps=3), warm.run(q0, dq0, steps=3)
    assert a.status == b.status == "completed"
    for name in ("t", "q", "dq", "torque", "grf", "controller_state", "impact_t", "impact_q_plus"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_a_continuous_loop_is_keyed_and_its_warm_path_gives_the_same_run(gait, monkeypatch, tmp_path):
    """The idealized closed loop (``mode="continuous"``, the Poincare and L2-gain tools) is keyed as the sampled one:
    a warm simulator loads the library without building the graph (8 s for an L2-gain loop) and runs bitwise alike."""
    log = tmp_path / "compile.jsonl"
    monkeypatch.setenv("HINFWALK_COMPILE_LOG", str(log))
    m = gait.model
    q0, dq0 = gait.deviated_initial_state(0.02)
    opts = SimOptions(section=1.6)

    def sim():
        return Simulator(m, ConstantTorque(np.full(m.n_u, 0.5)), mode="continuous", options=opts)

    with monkeypatch.context() as mp:
        mp.setattr(simulator_module, "load_compiled", _Returns(None))  # the cold path: the graph is built
        cold = sim()
    with monkeypatch.context() as mp:

        def no_graph(self, *args):
            raise AssertionError("the warm path built the closed loop's integration graph")

        mp.setattr(Simulator, "_integrate", functools.partialmethod(no_graph))
        warm = sim()
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["alias"] for r in records] == [False, True] and records[0]["digest"] == records[1]["digest"]
    a, b = cold.run(q0, dq0, steps=1, t_max=0.3), warm.run(q0, dq0, steps=1, t_max=0.3)
    assert a.status == b.status and a.t.size > 100
    for name in ("t", "q", "dq", "torque", "grf", "controller_state"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_a_missing_or_broken_alias_falls_back_to_building(gait, hzd, monkeypatch, tmp_path):
    key = "test-alias-" + str(tmp_path)
    assert _casadi.load_compiled(key) is None  # never recorded
    x = ca.SX.sym("x", 2)
    fn = ca.Function("alias_probe", [x], [ca.sin(x) + 1.0])
    (compiled,) = _casadi.compile_functions([fn], alias=key)
    (again,) = _casadi.load_compiled(key)
    assert np.array_equal(np.asarray(again(np.array([0.3, 0.4]))), np.asarray(compiled(np.array([0.3, 0.4]))))
    assert _casadi.load_compiled(key, flags=("-O0",)) is None  # recorded for other flags only
    monkeypatch.setenv("HINFWALK_COMPILE", "never")
    assert _casadi.load_compiled(key) is None
    monkeypatch.delenv("HINFWALK_COMPILE")
    path = _casadi._alias_path(key, _casadi.default_flags(), _casadi._compiler())
    path.write_text(json.dumps({"library": "../elsewhere.so", "functions": ["alias_probe"]}))
    assert _casadi.load_compiled(key) is None  # only a library of the cache itself
    path.write_text("{not json")
    assert _casadi.load_compiled(key) is None
    path.unlink()


def test_an_imu_sensors_settings_are_part_of_the_key(gait, key_of):
    import hinfwalk as hw

    m = gait.model
    ctrl = hw.controller(gait, "pd_luenberger")  # positions only
    joint = key_of(m, ctrl, sensor=JointSensor(velocities=False))
    imu = key_of(m, ctrl, sensor=IMUSensor(precision=0.01))
    assert None not in (joint, imu) and joint != imu
    assert imu != key_of(m, ctrl, sensor=IMUSensor(precision=0.02))


def test_a_monkeypatched_method_or_function_gives_no_key(gait, key_of, monkeypatch):
    # code replaced at run time is not in the source digest: a key would load the library of the original code
    ctrl = ConstantTorque(np.zeros(4))
    assert key_of(gait.model, ctrl) is not None
    original = ConstantTorque.casadi_update

    def mine(self, *args, **kwargs):  # a researcher's replacement, defined in a script
        return original(self, *args, **kwargs)

    with monkeypatch.context() as mp:
        mp.setattr(ConstantTorque, "casadi_update", mine)
        assert key_of(gait.model, ctrl) is None
    with monkeypatch.context() as mp:
        mp.setattr(_casadi, "spd_solve", lambda *a: None)  # a module-level function
        assert key_of(gait.model, ctrl) is None
    assert key_of(gait.model, ctrl) is not None  # restored
