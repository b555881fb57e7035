"""The persistent design cache: a stored design is the synthesized one, bit for bit; names change with every input."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from hinfwalk import _store
from hinfwalk.control import design_store
from hinfwalk.control.config import StateFeedbackConfig
from hinfwalk.control.registry import build_controller
from hinfwalk.control.synthesis import Syntheses
from hinfwalk.gait import load
from hinfwalk.sim import Simulator


@pytest.fixture()
def store(tmp_path, monkeypatch):
    monkeypatch.setenv("HINFWALK_CACHE", str(tmp_path))
    monkeypatch.delenv("HINFWALK_DESIGN_CACHE", raising=False)
    return tmp_path / "designs"


@pytest.fixture(scope="module")
def gait():
    return load("three_link")


def _robust(gait):
    return StateFeedbackConfig.robust(gait)


def _run(gait, designs):
    ctrl = build_controller(gait, _robust(gait), designs)
    q0, dq0 = gait.deviated_initial_state(0.05)
    return Simulator(gait.model, ctrl, sample_time=1e-3).run(q0, dq0, steps=2)


def test_a_stored_design_is_the_synthesized_one(store, gait):
    first = Syntheses(gait).state_feedback(_robust(gait))
    files = sorted(store.glob("state_feedback-*.pkl"))
    assert len(files) == 1
    again = Syntheses(gait).state_feedback(_robust(gait))  # a new cache: read from the store
    assert again is not first
    assert pickle.dumps(again, protocol=pickle.HIGHEST_PROTOCOL) == pickle.dumps(
        first, protocol=pickle.HIGHEST_PROTOCOL
    )
    stored = _run(gait, Syntheses(gait))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HINFWALK_DESIGN_CACHE", "0")
        fresh = _run(gait, Syntheses(gait))  # synthesized in this process
    assert stored.status == fresh.status and stored.steps == fresh.steps == 2
    for name in ("t", "q", "dq", "torque", "controller_state"):
        assert np.array_equal(getattr(stored, name), getattr(fresh, name)), name


def test_off_writes_nothing_and_a_broken_file_is_replaced(store, gait, monkeypatch):
    monkeypatch.setenv("HINFWALK_DESIGN_CACHE", "0")
    Syntheses(gait).state_feedback(_robust(gait))
    assert not list(store.glob("*.pkl"))
    monkeypatch.delenv("HINFWALK_DESIGN_CACHE")
    Syntheses(gait).state_feedback(_robust(gait))
    (path,) = store.glob("state_feedback-*.pkl")
    path.write_bytes(b"not a pickle")
    d = Syntheses(gait).state_feedback(_robust(gait))
    assert pickle.loads(path.read_bytes()).__class__ is d.__class__


def test_the_name_changes_with_the_configuration_and_the_gait(gait):
    rabbit = load("rabbit")
    key = (1e4, 0.1, (1.0, 1.0), "impact", None, None)
    names = {
        design_store.design_digest("state_feedback", gait, key),
        design_store.design_digest("output_feedback", gait, key),
        design_store.design_digest("state_feedback", rabbit, key),
        design_store.design_digest("state_feedback", gait, (1e4 * (1 + 1e-15),) + key[1:]),
    }
    assert len(names) == 4
    assert design_store.design_digest("state_feedback", gait, key) == design_store.design_digest(
        "state_feedback", load("three_link"), key
    )


def test_a_ctrl_c_while_reading_a_design_is_not_a_broken_file(store, gait, monkeypatch):
    """A Ctrl-C inside CasADi's unpickling surfaces as a SystemError caused by it: the store must not take it for an
    unreadable file and synthesize again (the interrupt would be lost)."""
    Syntheses(gait).state_feedback(_robust(gait))  # stored

    def interrupted(data):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as k:
            raise SystemError("<built-in function> returned a result with an exception set") from k

    monkeypatch.setattr(_store.pickle, "loads", interrupted)
    with pytest.raises(KeyboardInterrupt):
        Syntheses(gait).state_feedback(_robust(gait))
