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
