"""Shared by the export tests: one disturbed simulation, export and compiled library per controller design.

Every (robot, controller type, variant) is simulated once (3 steps from 5 % off the orbit
under a constant 5 N forward push at the hip, in CasADi's VM: bitwise the numbers of the
compiled simulator), saved and loaded back, exported through :func:`hinfwalk.deploy.export`
with the same syntheses, and compiled once with the system C compiler (``-O2``, cached by
the sources' hash).
"""

from dataclasses import dataclass
from pathlib import Path

import pytest

from hinfwalk.control.synthesis import Syntheses
from hinfwalk.deploy import ExportedController, ExportedLibrary, export
from hinfwalk.experiments.runner import run_scenario, scenario_gait, scenario_options
from hinfwalk.experiments.schema import Scenario, scenario_from_dict
from hinfwalk.sim import SimResult


def disturbed_scenario(robot: str, controller: str, variant: str, steps: int = 3) -> Scenario:
    return scenario_from_dict(
        {
            "name": f"export_{robot}_{controller}_{variant}",
            "robot": robot,
            "steps": steps,
            "initial": {"deviation": 0.05},
            "controller": {"type": controller, "variant": variant},
            "disturbances": {"hip_force": [5.0, 0.0]},
        }
    )


@dataclass
class Case:
    scenario: Scenario
    designs: Syntheses
    result: SimResult
    exported: ExportedController
    library: ExportedLibrary


class Cases:
    def __init__(self, root: Path):
        self.root = root
        self._designs: dict = {}
        self._cases: dict = {}

    def designs(self, scenario: Scenario) -> Syntheses:
        if scenario.robot not in self._designs:
            self._designs[scenario.robot] = Syntheses(scenario_gait(scenario))
        return self._designs[scenario.robot]

    def get(self, robot: str, controller: str, variant: str) -> Case:
        key = (robot, controller, variant)
        if key not in self._cases:
            sc = disturbed_scenario(*key)
            designs = self.designs(sc)
            run = run_scenario(sc, designs, options=scenario_options(sc, compile=False))
            run.save(self.root / "runs")
            result = SimResult.load(self.root / "runs" / sc.name)
            exported = export(scenario=sc, out=self.root / sc.name, designs=designs)
            self._cases[key] = Case(sc, designs, result, exported, ExportedLibrary.build(exported))
        return self._cases[key]


@pytest.fixture(scope="session")
def cases(tmp_path_factory) -> Cases:
    return Cases(tmp_path_factory.mktemp("export"))


@pytest.fixture(scope="session")
def robust_of(cases) -> Case:
    """The robust H-inf output feedback on RABBIT (the design the real-time budget is for)."""
    return cases.get("rabbit", "hinf_output_feedback", "robust")
