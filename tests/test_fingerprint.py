"""state_digest: a digest of an object graph's complete state (the key of the simulator's compiled chunk)."""

from __future__ import annotations

import copy
import functools

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hinfwalk._casadi import FastFunction
from hinfwalk._fingerprint import state_digest
from hinfwalk.control import ConstantTorque, JointPD
from hinfwalk.control.observer import TableSchedule

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=False),
    st.text(max_size=8),
    st.binary(max_size=8),
)
arrays = hnp.arrays(
    st.sampled_from([np.float64, np.float32, np.int64, np.bool_]), hnp.array_shapes(min_dims=0, max_dims=3, max_side=4)
)
values = st.recursive(
    st.one_of(scalars, arrays),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.lists(inner, max_size=4).map(tuple),
        st.dictionaries(st.text(max_size=4), inner, max_size=4),
    ),
    max_leaves=12,
)


def _same(a, b) -> bool:
    """Equal values of equal types, arrays bit for bit (the relation the digest must respect)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float):
        return repr(a) == repr(b)
    return a == b


@settings(max_examples=150, deadline=None)
@given(values, values)
def test_equal_digests_only_for_equal_values(a, b):
    assert state_digest(a) == state_digest(copy.deepcopy(a))  # a copy: the same digest
    if state_digest(a) == state_digest(b):
        assert _same(a, b)


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(np.float64, st.integers(1, 50), elements=st.floats(-1e6, 1e6)), st.data())
def test_one_ulp_anywhere_in_an_array_changes_the_digest(a, data):
    i = data.draw(st.integers(0, a.size - 1))
    b = a.copy()
    b[i] = np.nextafter(b[i], np.inf)
    assert state_digest(a) != state_digest(b)


def test_types_signs_orders_and_shapes_are_told_apart():
    pairs = [
        (1, True),
        (1, 1.0),
        (0.0, -0.0),
        ([1, 2], (1, 2)),
        ({"a": 1, "b": 2}, {"b": 2, "a": 1}),  # insertion order may change what is built
        (np.zeros((2, 3)), np.zeros((3, 2))),
        (np.zeros(3), np.zeros(3, dtype=np.float32)),
        (("ab", "c"), ("a", "bc")),
        (b"x", "x"),
    ]
    for a, b in pairs:
        assert state_digest(a) != state_digest(b), (a, b)
    assert state_digest({1, 2, 3}) == state_digest({3, 2, 1})  # sets have no order


def test_hinfwalk_objects_are_walked_attribute_by_attribute():
    assert state_digest(ConstantTorque([1.0, 2.0, 3.0, 4.0])) == state_digest(ConstantTorque([1.0, 2.0, 3.0, 4.0]))
    assert state_digest(ConstantTorque([1.0, 2.0, 3.0, 4.0])) != state_digest(ConstantTorque([1.0, 2.0, 3.0, 4.5]))
    assert state_digest(JointPD(np.zeros(4), kp=200.0)) != state_digest(JointPD(np.zeros(4), kp=201.0))
    assert state_digest(ConstantTorque(np.zeros(4))) != state_digest(JointPD(np.zeros(4), kp=1.0, kd=1.0))


def test_what_the_walk_does_not_know_gives_none():
    class Foreign:  # defined outside hinfwalk: its methods are not in the package's source digest
        pass

    assert state_digest(Foreign()) is None
    assert state_digest([1, {"a": Foreign()}]) is None
    assert state_digest(lambda x: x) is None  # a function of this module
    assert state_digest(np.sin) is None
    assert state_digest(open) is None


def test_cycles_shared_references_functions_and_partials():
    a: list = [1.0]
    a.append(a)
    assert state_digest(a) == state_digest(copy.deepcopy(a))
    shared = np.arange(3.0)
    assert state_digest([shared, shared]) != state_digest([shared, shared.copy()])  # conservative
    from hinfwalk.sim.simulator import offset_expr_at

    assert state_digest(functools.partial(offset_expr_at, n=3)) != state_digest(functools.partial(offset_expr_at, n=4))


def test_casadi_objects_by_their_serialization_and_fastfunction_by_its_function():
    x = ca.SX.sym("x", 2)
    f2, f3 = ca.Function("f", [x], [2 * x]), ca.Function("f", [x], [3 * x])
    assert state_digest(f2) == state_digest(ca.Function("f", [x], [2 * x]))
    assert state_digest(f2) != state_digest(f3)
    assert state_digest(ca.DM([1.0])) != state_digest(ca.DM([np.nextafter(1.0, 2.0)]))
    assert state_digest(FastFunction(f2)) is not None  # its C buffers are not walked
    assert state_digest(FastFunction(f2)) != state_digest(FastFunction(f3))


def test_declared_derived_attributes_are_skipped_and_their_sources_are_not():
    from hinfwalk.gait import load

    gait = load("rabbit")
    t = np.linspace(0.0, gait.orbit().period, 20)
    gains = np.ones((20, 2, 3))

    def schedule(values):
        return TableSchedule(gait, t, {"K": values})

    a, b = schedule(gains), schedule(gains.copy())
    assert state_digest(a) == state_digest(b)
    b.table = ca.Function("other", [ca.SX.sym("s")], [0])  # a derived attribute is not walked ...
    assert state_digest(a) == state_digest(b)
    changed = gains.copy()
    changed[7, 1, 2] = np.nextafter(1.0, 2.0)
    assert state_digest(a) != state_digest(schedule(changed))  # ... what it is built from is


@pytest.mark.parametrize("cls_path", ["hinfwalk.model.biped.PlanarBiped", "hinfwalk.control.observer.TableSchedule"])
def test_derived_declarations_name_existing_attributes(cls_path):
    """A typo in ``__fingerprint_derived__`` would leave a cache walked (slow, never wrong); keep them exact."""
    import importlib

    module, name = cls_path.rsplit(".", 1)
    cls = getattr(importlib.import_module(module), name)
    if name == "PlanarBiped":
        obj = cls("rabbit")
    else:
        from hinfwalk.gait import load

        gait = load("rabbit")
        obj = cls(gait, np.linspace(0.0, gait.orbit().period, 5), {"K": np.ones((5, 1, 1))})
    state = set(vars(obj)) | {s for k in type(obj).__mro__ for s in k.__dict__.get("__slots__", ())}
    assert set(cls.__fingerprint_derived__) <= state


#: The constructor arguments of each class that declares attributes derived, and where each is kept (so that the
#: fingerprint sees what the derived attributes are built from). A new argument fails this test: keep it in an
#: attribute the walk sees (not in a derived one), then add it here.
DERIVED_FROM = {
    "hinfwalk.model.biped.PlanarBiped": {"source": "description", "trig": "trig"},
    "hinfwalk.control.observer.TableSchedule": {
        "gait": "_source",
        "t": "_source",
        "tables": "_source",
        "kind": "kind",
        "name": "_source",
    },
    "hinfwalk.control.state_feedback.HinfStateFeedback": {
        "model": "model",
        "gait": "gait",
        "design": "design",
        "torque_limit": "torque_limit",
        "blend": "blend",
        "contact": "contact",
        "blend_from": "blend_from",
    },
    "hinfwalk.control.hzd.HZDController": {
        "model": "model",
        "gait": "gait",
        "kp": "kp",
        "kd": "kd",
        "torque_limit": "torque_limit",
        "blend": "blend",
        "contact": "contact",
        "blend_from": "blend_from",
    },
}


@pytest.mark.parametrize("cls_path", sorted(DERIVED_FROM))
def test_what_derived_attributes_are_built_from_is_kept(cls_path):
    import importlib
    import inspect

    module, name = cls_path.rsplit(".", 1)
    cls = getattr(importlib.import_module(module), name)
    params = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    assert set(params) == set(DERIVED_FROM[cls_path]), f"{cls_path}: constructor arguments changed: {params}"
    assert cls.__dict__.get("__fingerprint_derived__"), cls_path


def test_observer_controllers_keep_what_their_derived_attributes_are_built_from():
    """ObserverBasedController derives ``_zeta`` from the gait (kept) and caches functions in ``_fns``."""
    import inspect

    from hinfwalk.control.observer import ObserverBasedController

    assert set(ObserverBasedController.__fingerprint_derived__) == {"_zeta", "_fns"}
    assert "gait" in inspect.signature(ObserverBasedController.__init__).parameters


def test_cached_properties_do_not_make_the_history_part_of_the_digest():
    from hinfwalk.gait import load

    orbit = load("rabbit").orbit()
    a, b = copy.copy(orbit), copy.copy(orbit)  # copies hold the grid, not the splines
    b.zeta_at(1.6)  # builds and caches a spline in b
    assert "_zeta_spline" in vars(b) and "_zeta_spline" not in vars(a)
    assert state_digest(a) == state_digest(b)
    c = copy.copy(orbit)
    object.__setattr__(c, "zeta", np.nextafter(c.zeta, np.inf))  # a frozen dataclass
    assert state_digest(a) != state_digest(c)
