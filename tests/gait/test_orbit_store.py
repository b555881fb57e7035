"""The gait's nominal orbit kept on disk: the stored orbit is the computed one, bit for bit; names follow the inputs."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from hinfwalk.gait import Gait, load
from hinfwalk.gait.orbit import compute_orbit


@pytest.fixture()
def store(tmp_path, monkeypatch):
    monkeypatch.setenv("HINFWALK_CACHE", str(tmp_path))
    monkeypatch.delenv("HINFWALK_DESIGN_CACHE", raising=False)
    return tmp_path / "orbits"


@pytest.fixture(scope="module")
def gait():
    return load("three_link")


def _fresh(gait) -> Gait:
    """A new Gait object (no orbit cached in memory) of the same gait."""
    return Gait.from_dict(gait.to_dict())


def _bytes(orbit) -> bytes:
    """The orbit's pickle after one round trip (a computed orbit holds strided views, a loaded one copies)."""
    return pickle.dumps(pickle.loads(pickle.dumps(orbit)), protocol=pickle.HIGHEST_PROTOCOL)


def _same(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, dict):
            assert x.keys() == y.keys()
            assert all(np.array_equal(x[k], y[k]) for k in x), f.name
        else:
            assert np.array_equal(x, y), f.name


def test_the_stored_orbit_is_the_computed_one(store, gait):
    computed = compute_orbit(gait.model, gait.alpha, gait.theta_plus, gait.theta_minus, n=600)
    first = _fresh(gait).orbit(600)
    files = sorted(store.glob("orbit-*.pkl"))
    assert len(files) == 1
    again = _fresh(gait).orbit(600)  # read from the store
    assert again is not first
    assert _bytes(first) == _bytes(again) == _bytes(computed)
    _same(again, computed)
    assert np.array_equal(again.theta_at(again.time[::7]), computed.theta_at(computed.time[::7]))


def test_names_follow_the_grid_and_the_gait(store, gait):
    _fresh(gait).orbit(600)
    _fresh(gait).orbit(601)
    data = gait.to_dict()
    data["alpha"] = (np.asarray(data["alpha"]) * (1 + 1e-12)).tolist()
    other = Gait.from_dict(data)
    other.orbit(600)
    assert len(sorted(store.glob("orbit-*.pkl"))) == 3


def test_off_writes_nothing_and_a_broken_file_is_replaced(store, gait, monkeypatch):
    monkeypatch.setenv("HINFWALK_DESIGN_CACHE", "0")
    off = _fresh(gait).orbit(600)
    assert not list(store.glob("orbit-*.pkl"))
    monkeypatch.delenv("HINFWALK_DESIGN_CACHE")
    _fresh(gait).orbit(600)
    (path,) = store.glob("orbit-*.pkl")
    path.write_bytes(b"not a pickle")
    again = _fresh(gait).orbit(600)
    assert _bytes(again) == _bytes(off)
    _same(again, off)
    assert pickle.loads(path.read_bytes()) is not None  # replaced by a readable one
