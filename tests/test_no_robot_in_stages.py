"""No stage of the pipeline contains a robot's dimensions or RABBIT's formulas: they come from the model.

The source's code (comments and strings removed) is scanned for RABBIT's sizes
in array constructors and slices, its phase formula theta = q1 + q2/2, its
motor limit and its joint-friction numbers. RABBIT's numbers live in its
description (``model/robots/rabbit.toml``) and in the modules that exist for
backward compatibility with RABBIT's parameter set (listed in EXEMPT). A line
that matches by coincidence says why in a ``# robot-independent:`` comment.
"""

import io
import re
import tokenize
from pathlib import Path

import pytest

import hinfwalk

SRC = Path(hinfwalk.__file__).parent

#: modules allowed to hold RABBIT's numbers, and why
EXEMPT = {
    "model/parameters.py": "RABBIT's BipedParameters and constants (backward compatibility)",
    "model/description.py": (
        "description_from_parameters: RABBIT's topology from BipedParameters (backward compatibility)"
    ),
}

#: a line that carries this comment is robot-independent by its stated reason (a 4x4 transform, a terminal width)
MARKER = "# robot-independent:"

#: (pattern, what it is); matched against code without comments and strings
PATTERNS = [
    (
        r"\b(zeros|ones|eye|empty|identity|full)\(\s*\(?\s*(4|5|8|9|10|11|13)\s*[,)]",
        "an array sized by RABBIT's n, n_u, 2n or 2n_u",
    ),
    (r"\brange\(\s*(4|5|9|10)\s*\)", "a loop over RABBIT's coordinates"),
    (r"\bslice\(\s*(0|5)\s*,\s*(5|10)\s*\)", "a slice of RABBIT's state"),
    (r"\[\s*(:\s*(5|10)|(5|10)\s*:)\s*\]", "a slice of RABBIT's state"),
    (r"q\w*\[\s*\.*\s*,?\s*1\s*\]\s*/\s*2|0\.5\s*\*\s*q\w*\[\s*\.*\s*,?\s*1\s*\]", "RABBIT's phase theta = q1 + q2/2"),
    (r"\w+\[[^\]]*\b5\]\s*\+\s*0\.5\s*\*\s*\w+\[[^\]]*\b6\]", "RABBIT's theta' = dq1 + dq2/2 from a state vector"),
    (r"\b150(\.0*)?\b", "RABBIT's motor limit"),
    (r"\b(2\.1\s*,\s*1\.02|1\.02\s*,\s*1\.02)\b", "RABBIT's joint friction (88)"),
]


def _code_only(text: str) -> list[tuple[int, str]]:
    """(line number, code) with comments and string literals blanked."""
    lines = text.splitlines()
    out = [list(line) for line in lines]
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type in (tokenize.COMMENT, tokenize.STRING) or tok.type == getattr(tokenize, "FSTRING_MIDDLE", -1):
            (r0, c0), (r1, c1) = tok.start, tok.end
            for r in range(r0, r1 + 1):
                row = out[r - 1]
                a = c0 if r == r0 else 0
                b = c1 if r == r1 else len(row)
                row[a:b] = " " * (b - a)
    return [(i + 1, "".join(row)) for i, row in enumerate(out)]


def _files():
    return sorted(p for p in SRC.rglob("*.py") if p.relative_to(SRC).as_posix() not in EXEMPT)


def test_the_scan_finds_what_it_looks_for():
    sample = (
        "x = np.zeros(5)\ntheta = q[0] + q[1] / 2\ny = s[:10]\nlimit = 150.0\n# np.zeros(5) in a comment\n'np.eye(5)'\n"
    )
    hits = [what for _, code in _code_only(sample) for pat, what in PATTERNS if re.search(pat, code)]
    assert len(hits) == 4


@pytest.mark.parametrize("path", _files(), ids=lambda p: p.relative_to(SRC).as_posix())
def test_no_robot_dimension_or_rabbit_formula_in_the_stages(path):
    found = []
    text = path.read_text()
    raw = text.splitlines()
    for lineno, code in _code_only(text):
        if MARKER in raw[lineno - 1]:
            continue
        for pat, what in PATTERNS:
            if re.search(pat, code):
                found.append(f"{path.relative_to(SRC)}:{lineno}: {what}: {code.strip()}")
    assert not found, "\n".join(found)
