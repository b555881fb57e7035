import os

import numpy as np
import pytest

from hinfwalk.model import rabbit


@pytest.fixture(scope="session")
def model():
    return rabbit()


@pytest.fixture(scope="session")
def model_no_rotor():
    return rabbit(rotor_inertia=False)


def random_state(rng, scale_q=1.0, scale_dq=3.0):
    q = np.array([np.pi / 2, 0, 0, 0, 0]) + rng.uniform(-scale_q, scale_q, 5)
    dq = rng.uniform(-scale_dq, scale_dq, 5)
    return q, dq


def _run_difference(a, b) -> list:
    """The fields of two SimResults that differ bitwise (arrays, ``meta`` but wall times, status)."""
    import dataclasses

    bad = [
        f.name
        for f in dataclasses.fields(a)
        if isinstance(getattr(a, f.name), np.ndarray)
        and not (
            getattr(a, f.name).shape == getattr(b, f.name).shape
            and np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=True)
        )
    ]
    bad += [k for k in a.meta if "wall" not in k and a.meta[k] != b.meta.get(k)]
    if (a.status, a.fall_reason, a.end_time) != (b.status, b.fall_reason, b.end_time):
        bad.append("status")
    return bad


@pytest.fixture(scope="session")
def run_difference():
    """``run_difference(a, b)``: the fields in which two runs differ, bitwise (empty: the same run)."""
    return _run_difference


def pytest_runtest_setup(item):
    """With ``$HINFWALK_COMPILE_LOG`` set (bench/suite_cold.py), each compile record names the test that ran it."""
    if os.environ.get("HINFWALK_COMPILE_LOG"):
        os.environ["HINFWALK_COMPILE_CONTEXT"] = item.nodeid


def _sigint_ignored_or_blocked() -> tuple[bool, bool]:
    """Whether this thread ignores or blocks SIGINT at the OS level (a C library can do either unseen by Python).

    Both pass to the subprocesses it starts: a later test's Ctrl-C would not reach them.
    """
    try:
        with open("/proc/thread-self/status") as fh:
            masks = {k: int(v, 16) for k, v in (ln.split(":") for ln in fh if ln.startswith(("SigIgn:", "SigBlk:")))}
    except (OSError, ValueError):
        return False, False
    bit = 1 << (2 - 1)  # SIGINT is signal 2
    return bool(masks.get("SigIgn", 0) & bit), bool(masks.get("SigBlk", 0) & bit)


@pytest.fixture(autouse=True)
def _sigint_disposition_kept():
    """A test leaves SIGINT as it found it: subprocesses of later tests would inherit an ignored SIGINT."""
    import signal

    before = signal.getsignal(signal.SIGINT), _sigint_ignored_or_blocked()
    yield
    after = signal.getsignal(signal.SIGINT), _sigint_ignored_or_blocked()
    assert after == before, f"the test changed SIGINT's (handler, (ignored, blocked)) from {before!r} to {after!r}"
