"""Each stage's public surface: what ARCHITECTURE.md's stage table names is exported, and every export exists."""

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STAGES = ["model", "gait", "transverse", "riccati", "control", "sim", "report", "experiments", "deploy"]


def _table_rows() -> dict[str, str]:
    rows = {}
    for line in (ROOT / "ARCHITECTURE.md").read_text().splitlines():
        m = re.match(r"\|\s*\d+ \w+\s*\|\s*`hinfwalk\.(\w+)`\s*\|(.*)\|\s*$", line)
        if m:
            rows[m.group(1)] = m.group(2)
    return rows


def test_the_stage_table_lists_every_stage():
    assert sorted(_table_rows()) == sorted(STAGES)


@pytest.mark.parametrize("stage", STAGES)
def test_names_in_the_stage_table_are_exported(stage):
    pkg = importlib.import_module(f"hinfwalk.{stage}")
    row = _table_rows()[stage]
    # the classes and functions the row names bare (not dotted paths, not method or attribute names)
    names = {
        n
        for n in re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", row)
        if n[0].isupper() or re.search(rf"^def {n}\(", _sources(stage), flags=re.M)
    }
    missing = sorted(n for n in names if n not in pkg.__all__ and not n.isupper())
    assert not missing, f"ARCHITECTURE.md names {missing} for hinfwalk.{stage}, which does not export them"


@pytest.mark.parametrize("stage", STAGES)
def test_every_export_exists(stage):
    pkg = importlib.import_module(f"hinfwalk.{stage}")
    for name in pkg.__all__:
        assert getattr(pkg, name) is not None, name


def _sources(stage: str) -> str:
    return "\n".join(p.read_text() for p in (ROOT / "src" / "hinfwalk" / stage).rglob("*.py"))


def test_no_module_imports_another_modules_private_names():
    offenders = []
    for path in (ROOT / "src" / "hinfwalk").rglob("*.py"):
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            m = re.match(r"\s*from (\.+[\w.]*) import (.+)", line)
            if not m or m.group(1).lstrip(".").split(".")[0] in ("_casadi", "_io", "_validation", "_store", "_hermite"):
                continue
            private = [
                n.strip().split(" as ")[0] for n in m.group(2).strip("()").split(",") if n.strip().startswith("_")
            ]
            if private:
                offenders.append(f"{path.relative_to(ROOT)}:{lineno}: {line.strip()}")
    assert not offenders, "\n".join(offenders)
