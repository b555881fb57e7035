"""PeriodicRiccatiSolution: save/load, periodic evaluation, eigenvalues, plotting."""

import dataclasses
import json

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from riccati_testsystems import time_varying_system

from hinfwalk.riccati import PeriodicRiccatiSolution, solve_periodic_riccati


@pytest.fixture(scope="module")
def sol():
    d = time_varying_system(seed=5, n=3, T=0.8)
    return solve_periodic_riccati(d["A"], d["B1"], d["B2"], d["C1"], d["period"], d["jump"], 10.0, 1e-2, n_grid=400)


def test_save_load_roundtrip(sol, tmp_path):
    path = sol.save(tmp_path / "sub" / "P")
    assert path == tmp_path / "sub" / "P.npz" and path.exists()
    meta = json.loads((tmp_path / "sub" / "P.json").read_text())
    assert meta["gamma"] == 10.0 and meta["direction"] == "backward"
    back = PeriodicRiccatiSolution.load(tmp_path / "sub" / "P.npz")
    for f in dataclasses.fields(PeriodicRiccatiSolution):
        a, b = getattr(sol, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b, f.name
    np.testing.assert_array_equal(back.P_at(0.123), sol.P_at(0.123))
    (tmp_path / "x.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="not a saved PeriodicRiccatiSolution"):
        PeriodicRiccatiSolution.load(tmp_path / "x")
    with pytest.raises(FileNotFoundError):
        PeriodicRiccatiSolution.load(tmp_path / "missing")


@settings(max_examples=25, deadline=None)
@given(u=st.floats(0.0, 1.0 - 1e-9), k=st.integers(-5, 5))
def test_P_at_is_periodic(sol, u, k):
    T = sol.period
    t = u * T
    np.testing.assert_allclose(sol.P_at(t + k * T), sol.P_at(t), rtol=1e-9, atol=1e-9 * np.abs(sol.P).max())
    v = sol.P_at(t)
    np.testing.assert_array_equal(v, v.T)


def test_P_at_nodes_and_impacts(sol):
    T = sol.period
    np.testing.assert_allclose(sol.P_at(sol.t[:-1]), sol.P[:-1], rtol=1e-13, atol=1e-13)
    # exact multiples of the period are just after an impact: 0+ values
    for k in (0, 1, 3, 5, -2, 17):
        np.testing.assert_allclose(sol.P_at(k * T), sol.P[0], rtol=1e-12)
    # just before the impact: T-
    np.testing.assert_allclose(sol.P_at(T * (1 - 1e-13)), sol.P[-1], rtol=1e-9)
    assert sol.P_at([0.1, 0.2, 0.3]).shape == (3, sol.n, sol.n)
    assert sol.P_at(np.zeros((2, 2))).shape == (2, 2, sol.n, sol.n)
    with pytest.raises(ValueError):
        sol.P_at(np.nan)


def test_eigenvalues(sol):
    ev = sol.eigenvalues
    assert ev.shape == (sol.t.size, sol.n)
    assert np.all(np.diff(ev, axis=1) >= 0)
    assert np.all(ev > 0)
    np.testing.assert_allclose(ev[17], np.linalg.eigvalsh(sol.P[17]))


def test_immutable(sol):
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.gamma = 3.0
    with pytest.raises(ValueError):
        sol.P[0, 0, 0] = 1.0
    assert "PeriodicRiccatiSolution(n=3" in repr(sol)


def test_plot(sol):
    fig, ax = sol.plot()
    assert ax.get_yscale() == "log"
    assert "[s]" in ax.get_xlabel() and "eigenvalues" in ax.get_ylabel()
    assert len(ax.get_lines()) == sol.n
    from matplotlib.figure import Figure

    other = Figure()
    ax2 = other.add_subplot()
    fig2, ax3 = sol.plot(ax=ax2)
    assert fig2 is other and ax3 is ax2
