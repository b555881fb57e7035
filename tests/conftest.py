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
