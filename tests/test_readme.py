"""The README's Python snippets run as written (in order, in one namespace), and its commands exist."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
SKIP = "<!-- not run by the tests"


def _python_blocks():
    text = README.read_text()
    blocks = []
    for m in re.finditer(r"```python\n(.*?)```", text, flags=re.S):
        before = text[: m.start()].rstrip().splitlines()[-1] if text[: m.start()].strip() else ""
        if not before.startswith(SKIP):
            blocks.append(m.group(1))
    return blocks


def test_readme_python_snippets_run(tmp_path, monkeypatch):
    blocks = _python_blocks()
    assert len(blocks) >= 3
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    for i, code in enumerate(blocks):
        try:
            exec(compile(code, f"README.md python block {i + 1}", "exec"), ns)
        except Exception as exc:  # pragma: no cover - the failure message is the point
            pytest.fail(f"README python block {i + 1} failed: {type(exc).__name__}: {exc}\n{code}")
    assert ns["walk"].status == "completed" and ns["walk"].steps == 6


def test_readme_commands_are_real_commands():
    from typer.main import get_command

    from hinfwalk.cli import app

    cli = get_command(app)
    text = README.read_text()
    for line in re.findall(r"^hinfwalk ([a-z][a-z-]*(?: [a-z]+)?)", text, flags=re.M):
        words = line.split()
        cmd = cli.commands.get(words[0])
        assert cmd is not None, f"README names `hinfwalk {words[0]}`, which does not exist"
        if (
            len(words) > 1
            and hasattr(cmd, "commands")
            and words[1] in ("list", "info", "plot", "optimize", "gains", "show", "specs")
        ):
            assert words[1] in cmd.commands, f"README names `hinfwalk {line}`, which does not exist"
