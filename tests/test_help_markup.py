"""Help texts keep their bracketed words: Rich markup would eat an unescaped ``[gait]`` (it reads it as a style tag)."""

import re

import pytest
from typer.main import get_command
from typer.testing import CliRunner

from hinfwalk.cli import app


def _commands():
    def walk(c, path):
        yield path, c
        for name, sub in sorted(getattr(c, "commands", {}).items()):
            yield from walk(sub, [*path, name])

    return list(walk(get_command(app), []))


def _bracketed(text: str) -> list[str]:
    return re.findall(r"\[[A-Za-z_][\w.]*\]", (text or "").replace("\\[", "["))


CASES = [
    (path, word)
    for path, cmd in _commands()
    for text in [cmd.help, *(getattr(p, "help", None) for p in cmd.params)]
    for word in _bracketed(text)
]


def test_some_help_text_has_brackets():
    assert CASES, "no help text with a bracketed word: the test below checks nothing"


@pytest.mark.parametrize("path, word", CASES, ids=[f"{' '.join(p)}:{w}" for p, w in CASES])
def test_bracketed_words_survive_rendering(path, word):
    out = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": "200"}).output
    assert word in out, f"{' '.join(path)} --help lost {word!r} (escape it as \\\\{word} for Rich)"
