"""The notebook-style examples in examples/ run, reach their numbers, and design in under 10 s."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_passive_walkers_example():
    r = _load("orbital_passive_walkers").main(verbose=False)
    assert r["wheel_eigenvalue_relative_error"] <= 1e-10
    assert abs(abs(r["walker_eigenvalues"][0]) - 0.589113185) < 1e-8
    assert r["wheel_time"] < 10 and r["walker_time"] < 10


@pytest.mark.slow
def test_compass_gait_example():
    r = _load("orbital_compass_gait").main(verbose=False, basins=True, basin_amplitudes=(0.1, 0.3))
    assert np.abs(r["open_loop_multipliers"]).max() > 1.0  # the flat-ground orbit is unstable without feedback
    # the controlled flat-ground gait keeps at least as many starts 10 % off as the passive one and more 30 % off
    # (measured: passive 0.5, 0; LQR 0.625, 0.5 -- the example's docstring has the whole table)
    passive, lqr = r["basin_passive_slope"], r["basin_lqr_flat"]
    assert lqr[0] >= passive[0] and lqr[1] > passive[1] and lqr[1] >= 0.5
    for name in ("lqr", "hinf"):
        assert np.abs(r[f"{name}_multipliers"]).max() < 1.0
        assert r[f"{name}_certificate_radius"] < 1.0
        assert r[f"{name}_deviation_converged"]
    assert r["design_time_lqr"] < 10 and r["design_time_hinf"] < 10


@pytest.mark.slow
def test_cart_pole_example():
    r = _load("orbital_cart_pole").main(verbose=False)
    assert np.allclose(np.abs(r["open_loop_multipliers"]), 1.0, atol=1e-3)
    assert r["lqr_certificate_radius"] < 1.0 and r["output_feedback_certificate_radius"] < 1.0
    assert r["lqr_deviation_converged"] and r["output_feedback_deviation_converged"]
    assert r["conditions_ok"]
    assert r["gamma_min"] <= r["gamma_min_output_feedback"] < r["gamma"]
    assert r["design_time_lqr"] < 10 and r["design_time_output_feedback"] < 10
