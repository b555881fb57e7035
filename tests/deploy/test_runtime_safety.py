"""Bad input at run time: each case gives its documented status code and safe output (header, README).

On the robust H-inf output feedback of RABBIT (y = q, 5 entries; motor limit 150 N m) and,
for the velocity entries, the robust HZD (y = (q, dq)).
"""

import ctypes

import numpy as np
import pytest

from hinfwalk.deploy import STATUS


@pytest.fixture(scope="module")
def lib(robust_of):
    return robust_of.library


@pytest.fixture(scope="module")
def log(robust_of):
    """The first 300 logged samples: (t, y) of a walk."""
    res = robust_of.result
    return res.t[:300].copy(), res.measurement[:300].copy(), res.controller_state[0].copy()


def started(lib, log, k: int = 50, **config):
    """An instance initialized from the log and advanced k samples (all accepted)."""
    t, y, z0 = log
    inst = lib.instance()
    assert inst.init(t[0], None, z0, lib.config(**config)) == STATUS["OK"]
    for i in range(k):
        status, _ = inst.step(t[i], y[i], False)
        assert status == STATUS["OK"]
    return inst


def test_the_status_codes_are_the_headers(robust_of):
    header = robust_of.exported.header.read_text()
    prefix = robust_of.exported.name.upper()
    for name, value in STATUS.items():
        assert f"#define {prefix}_{name} " in header
        assert robust_of.library.status_name(value) == name
        line = next(ln for ln in header.splitlines() if ln.startswith(f"#define {prefix}_{name} "))
        assert int(line.split()[2].strip("()")) == value


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_measurement_holds_the_last_torque(lib, log, bad):
    t, y, _ = log
    inst = started(lib, log)
    last = inst.raw_torque()
    z = inst.state()
    y_bad = y[50].copy()
    y_bad[2] = bad
    status, tau = inst.step(t[50], y_bad, False)
    assert status == STATUS["BAD_MEASUREMENT"]
    np.testing.assert_array_equal(tau, last)  # held
    np.testing.assert_array_equal(inst.state(), z)  # the state did not advance


def test_an_out_of_range_measurement_is_rejected(lib, log):
    t, y, _ = log
    cfg = lib.default_config()
    inst = started(lib, log)
    for j in range(lib.n_y):
        for edge, push in ((cfg.y_max[j], 1e-6), (cfg.y_min[j], -1e-6)):
            y_bad = y[50].copy()
            y_bad[j] = edge + push
            status, _ = inst.step(t[50], y_bad, False)
            assert status == STATUS["BAD_MEASUREMENT"], (j, edge)
    status, _ = inst.step(t[50], y[50], False)
    assert status == STATUS["OK"]


def test_the_hold_ends_after_max_hold_samples(lib, log):
    t, y, _ = log
    inst = started(lib, log, max_hold_samples=3)
    last = inst.raw_torque()
    assert np.all(np.abs(last) > 0)
    outs = [inst.step(t[50 + i], np.full(lib.n_y, np.nan), False) for i in range(5)]
    assert [s for s, _ in outs] == [STATUS["BAD_MEASUREMENT"]] * 5
    for i, (_, tau) in enumerate(outs):
        np.testing.assert_array_equal(tau, last if i < 3 else np.zeros(lib.n_u))
    status, tau = inst.step(t[55], y[55], False)  # a good sample again: accepted, the count restarts
    assert status == STATUS["OK"] and np.all(tau != 0)


def test_a_phase_far_outside_the_gait_gives_zero_torque(lib, log, robust_of):
    t, y, _ = log
    m = lib.manifest
    inst = started(lib, log)
    z = inst.state()
    row = np.array(m["phase_row"])
    j = int(np.argmax(row != 0))  # shift the coordinate that carries the phase, within its accepted range
    y_bad = y[50].copy()
    theta = row @ y_bad[: lib.n_q]
    shift = (m["defaults"]["phase_max"] - theta + 0.05) / row[j]
    y_bad[j] += shift
    assert m["defaults"]["y_min"][j] <= y_bad[j] <= m["defaults"]["y_max"][j]
    status, tau = inst.step(t[50], y_bad, False)
    assert status == STATUS["PHASE_OUT_OF_RANGE"]
    np.testing.assert_array_equal(tau, np.zeros(lib.n_u))
    np.testing.assert_array_equal(inst.state(), z)
    assert inst.phase() == pytest.approx(row @ y_bad[: lib.n_q], abs=1e-12)
    assert inst.phase() > m["defaults"]["phase_max"]


def test_a_torque_beyond_the_motor_limit_is_clipped(lib, log):
    t, y, _ = log
    free = started(lib, log, k=0, torque_limit=None)
    low = started(lib, log, k=0, torque_limit=10.0)
    seen = 0
    for i in range(100):
        s_free, tau_free = free.step(t[i], y[i], False)
        s_low, tau_low = low.step(t[i], y[i], False)
        assert s_free == STATUS["OK"]
        beyond = np.abs(tau_free) > 10.0
        assert s_low == (STATUS["SATURATED"] if beyond.any() else STATUS["OK"])
        np.testing.assert_array_equal(tau_low, np.clip(tau_free, -10.0, 10.0))
        np.testing.assert_array_equal(low.raw_torque(), tau_free)  # the controller's own torque
        np.testing.assert_array_equal(low.state(), free.state())  # advanced as without the clip
        seen += int(beyond.any())
    assert seen > 50


def test_the_default_limit_is_the_robots(lib, robust_of):
    cfg = lib.default_config()
    assert (
        [cfg.torque_limit[j] for j in range(lib.n_u)]
        == [150.0] * lib.n_u
        == [robust_of.designs.gait.model.torque_limit] * lib.n_u
    )


def test_a_non_finite_controller_output_gives_zero_and_keeps_the_state(lib, log):
    t, y, _ = log
    inst = started(lib, log)
    huge = np.full(lib.n_z, 1e300)
    assert inst.set_state(huge) == STATUS["OK"]
    status, tau = inst.step(t[50], y[50], False)
    assert status == STATUS["NONFINITE_OUTPUT"]
    np.testing.assert_array_equal(tau, np.zeros(lib.n_u))
    np.testing.assert_array_equal(inst.state(), huge)


def test_an_impact_of_a_rejected_sample_is_applied_at_the_next_accepted_one(lib, log):
    t, y, _ = log
    a, b = started(lib, log), started(lib, log)
    status, _ = a.step(t[50], np.full(lib.n_y, np.nan), True)  # the touchdown sample is lost
    assert status == STATUS["BAD_MEASUREMENT"]
    sa, tau_a = a.step(t[51], y[51], False)
    sb, tau_b = b.step(t[51], y[51], True)
    assert sa == sb == STATUS["OK"]
    np.testing.assert_array_equal(tau_a, tau_b)
    np.testing.assert_array_equal(a.state(), b.state())
    sa, tau_a = a.step(t[52], y[52], False)  # applied once only
    sb, tau_b = b.step(t[52], y[52], False)
    np.testing.assert_array_equal(tau_a, tau_b)


def test_bad_arguments(lib, log):
    t, y, z0 = log
    inst = started(lib, log)
    assert inst.step(np.nan, y[50], False)[0] == STATUS["BAD_ARGUMENT"]
    tau = np.full(lib.n_u, 7.0)
    ptr = ctypes.POINTER(ctypes.c_double)
    assert lib._step(inst._handle, 0.05, None, 0, tau.ctypes.data_as(ptr)) == STATUS["BAD_ARGUMENT"]  # y = NULL
    np.testing.assert_array_equal(tau, np.zeros(lib.n_u))
    assert lib._step(inst._handle, 0.05, y[50].ctypes.data_as(ptr), 0, None) == STATUS["BAD_ARGUMENT"]  # tau = NULL
    fresh = lib.instance()
    for cfg in (lib.config(sample_time=0.0), lib.config(sample_time=np.nan), lib.config(torque_limit=-1.0),
                lib.config(torque_limit=np.nan), lib.config(y_min=1.0, y_max=0.0),
                lib.config(phase_min=2.0, phase_max=1.0), lib.config(max_hold_samples=-1)):  # fmt: skip
        assert fresh.init(0.0, y[0], None, cfg) == STATUS["BAD_ARGUMENT"]
    bad_z = z0.copy()
    bad_z[3] = np.nan
    assert fresh.init(0.0, None, bad_z) == STATUS["BAD_ARGUMENT"]
    assert fresh.init(0.0, None, None) == STATUS["BAD_ARGUMENT"]  # neither y0 nor z0
    assert fresh.init(0.0, np.full(lib.n_y, np.nan)) == STATUS["BAD_MEASUREMENT"]
    assert fresh.step(0.0, y[0], False)[0] == STATUS["NOT_INITIALIZED"]  # every failed init leaves it uninitialized
    assert inst.set_state(bad_z) == STATUS["BAD_ARGUMENT"]


def test_step_before_init(lib, log):
    t, y, _ = log
    inst = lib.instance()
    status, tau = inst.step(t[0], y[0], False)
    assert status == STATUS["NOT_INITIALIZED"]
    np.testing.assert_array_equal(tau, np.zeros(lib.n_u))
    assert np.isnan(inst.phase())


def test_velocity_entries_are_range_checked_too(cases):
    case = cases.get("rabbit", "hzd", "robust")
    lib, res = case.library, case.result
    inst = lib.instance()
    assert inst.init(res.t[0], res.measurement[0]) == STATUS["OK"]
    n = lib.n_q
    y_bad = res.measurement[1].copy()
    y_bad[n + 1] = lib.default_config().y_max[n + 1] + 0.5
    assert inst.step(res.t[1], y_bad, False)[0] == STATUS["BAD_MEASUREMENT"]
    assert inst.step(res.t[1], res.measurement[1], False)[0] == STATUS["OK"]


def test_the_accessors(lib, log, robust_of):
    inst = started(lib, log)
    m = lib.manifest
    z = inst.state()
    x = inst.plant_estimate()
    np.testing.assert_array_equal(x, z[m["plant_estimate_index"]])
    assert inst.estimated_phase() == pytest.approx(np.array(m["phase_row"]) @ x[: lib.n_q], abs=1e-12)
    d = inst.diagnostics()
    assert d.shape == (len(m["diagnostic_names"]),) and np.all(np.isfinite(d))
    np.testing.assert_allclose(d, robust_of.result.diagnostics[49], rtol=0, atol=1e-9)  # the 50th sample's
