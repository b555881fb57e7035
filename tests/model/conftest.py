import pytest

from hinfwalk.model import list_robots, load

ROBOTS = list_robots()


@pytest.fixture(scope="session", params=ROBOTS)
def robot(request):
    """Every shipped robot's model."""
    return load(request.param)
