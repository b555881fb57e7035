"""The front door: ``import hinfwalk as hw`` gives the pipeline's everyday objects, lazily and without side effects."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import hinfwalk as hw


def _run_python(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_every_front_door_name_resolves():
    for name in hw.__all__:
        assert getattr(hw, name) is not None, name
    assert set(hw.__all__) <= set(dir(hw))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        hw.nope  # noqa: B018


def test_import_is_light_and_leaves_the_matplotlib_backend_alone():
    # importing hinfwalk loads neither CasADi nor matplotlib; using it (a gait, a figure) keeps the user's backend
    out = _run_python(
        """
        import sys
        import hinfwalk as hw
        print(sorted(m for m in ("casadi", "matplotlib", "dask", "mujoco", "pyarrow", "scipy") if m in sys.modules))
        import matplotlib
        matplotlib.use("svg")
        gait = hw.load_gait("three_link")
        fig = gait.plot()
        print(matplotlib.get_backend())
        """
    )
    loaded, backend = out.splitlines()[-2:]
    assert loaded == "[]"
    assert backend == "svg"


def test_a_stored_design_walks_without_the_heavy_imports():
    """With its design stored, a walk imports no plotting, sweep, table or interpolation stack."""
    code = """
        import sys
        import hinfwalk as hw
        gait = hw.load_gait("three_link")
        run = hw.simulate(hw.controller(gait, "hinf_output_feedback"), gait.initial_state(), steps=2)
        heavy = ("matplotlib", "dask", "distributed", "pyarrow", "pandas", "mujoco", "scipy.interpolate",
                 "scipy.optimize", "scipy.integrate", "scipy.linalg")
        print(run.status, sorted(m for m in heavy if m in sys.modules))
        """
    _run_python(code)  # the first time may synthesize (and fill the design store)
    assert _run_python(code).splitlines()[-1] == "completed []"


def test_controller_names_the_bad_field_and_the_known_types():
    gait = hw.load_gait("three_link")
    with pytest.raises(ValueError, match="controller.type must be one of .*hinf_output_feedback"):
        hw.controller(gait, "lqr")
    with pytest.raises(ValueError, match="gamma"):
        hw.controller(gait, "hinf_output_feedback", gamma=-1.0)
    with pytest.raises(ValueError, match="variant"):
        hw.controller(gait, "hzd", variant="fast")


def test_arguments_in_the_wrong_order_say_which_comes_first():
    gait = hw.load_gait("three_link")
    with pytest.raises(TypeError, match=r"takes the controller type first.*got a Gait"):
        hw.controller_config(gait, "hzd")
    with pytest.raises(TypeError, match=r"takes the gait first \(hinfwalk.load_gait\('three_link'\)"):
        hw.controller("three_link", "hzd")


def test_a_controller_for_another_sample_time_scales_its_observer():
    gait = hw.load_gait("three_link")
    fast = hw.controller(gait, "hinf_output_feedback")
    slow = hw.controller(gait, "hinf_output_feedback", sample_time=0.02)
    rate, rate_1ms = slow.design.disturbance.rates[0], fast.design.disturbance.rates[0]
    assert rate == pytest.approx(rate_1ms * np.sqrt(1 / 20), rel=1e-14)
    assert slow.observer_substeps == 10 and fast.observer_substeps == 1
    # the three-link biped at 20 ms samples: the controller made for them walks, the 1 ms one falls at once
    assert hw.simulate(slow, gait.initial_state(), steps=2, sample_time=0.02).status == "completed"
    assert hw.simulate(fast, gait.initial_state(), steps=2, sample_time=0.02).status == "fall"
    # 5 ms: three observer substeps (one per 2 ms; with one, the filter diverged within 15 ms)
    five = hw.controller(gait, "hinf_output_feedback", sample_time=0.005)
    assert five.observer_substeps == 3
    # in CasADi's VM (the same numbers as the compiled chunk; the 20 ms runs above take it anyway: more than
    # ten substeps per sample), without 6-8 s of C for this one run
    vm = hw.SimOptions(compile=False)
    assert hw.simulate(five, gait.initial_state(), steps=2, sample_time=0.005, options=vm).status == "completed"


def test_simulate_checks_its_arguments():
    gait = hw.load_gait("three_link")
    ctrl = hw.controller(gait, "hzd")
    with pytest.raises(ValueError, match="initial_state must be a pair"):
        hw.simulate(ctrl, np.zeros(3))
    with pytest.raises(ValueError, match="engine must be one of rigid, mujoco"):
        hw.simulate(ctrl, gait.initial_state(), engine="bullet")
    with pytest.raises(TypeError, match="controller must be"):
        hw.simulate("hzd", gait.initial_state())


def test_the_front_door_walks_like_the_stages_it_joins():
    """hw.controller + hw.simulate is the registry's controller on the rigid simulator, bit for bit."""
    from hinfwalk.control.config import controller_config
    from hinfwalk.control.registry import build_controller
    from hinfwalk.sim import Simulator

    gait = hw.load_gait("three_link")
    front = hw.simulate(hw.controller(gait, "hinf_output_feedback"), gait.deviated_initial_state(0.05), steps=3)
    ctrl = build_controller(gait, controller_config("hinf_output_feedback", gait))
    stages = Simulator(gait.model, ctrl).run(*gait.deviated_initial_state(0.05), steps=3)
    assert front.status == stages.status == "completed"
    for name in ("t", "q", "dq", "torque", "controller_state"):
        assert np.array_equal(getattr(front, name), getattr(stages, name)), name
    names = front.diagnostics.names
    assert names and np.array_equal(front.diagnostics[names[0]], np.asarray(front.diagnostics)[:, 0], equal_nan=True)
