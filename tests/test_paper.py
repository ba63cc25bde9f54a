"""The paper's equation numbers against its LaTeX source, counted independently here: one
number per row of each numbered equation/align/eqnarray environment, ``\\nonumber`` rows
skipped, a label on an unnumbered row naming the next numbered row (as amsmath does).

The source is not part of the project: point ``ENCIRCLE_PAPER_TEX`` at it to run the check."""

import os
import re
from pathlib import Path

import pytest

from encircle.paper.scenarios import CITATION, EQUATION_NUMBERS, eq

SOURCE = Path(os.environ.get("ENCIRCLE_PAPER_TEX", "paper.tex"))
_NESTED = ("pmatrix", "bmatrix", "matrix", "array", "cases", "vmatrix", "aligned", "split")


def _rows(body):
    rows, depth, cur, i = [], 0, "", 0
    while i < len(body):
        m = re.match(r"\\(begin|end)\{(\w+)\}", body[i:])
        if m and m.group(2) in _NESTED:
            depth += 1 if m.group(1) == "begin" else -1
            cur += m.group(0)
            i += len(m.group(0))
        elif body.startswith("\\\\", i) and depth == 0:
            rows.append(cur)
            cur, i = "", i + 2
        else:
            cur += body[i]
            i += 1
    return rows + [cur]


def _numbers(src):
    src = re.sub(r"(?<!\\)%.*", "", src)
    envs = re.finditer(r"\\begin\{(equation|align|eqnarray)(\*?)\}(.*?)\\end\{\1\2\}", src, re.S)
    n, out, pending = 0, {}, []
    for m in envs:
        kind, star, body = m.groups()
        if star:
            continue
        rows = [body] if kind == "equation" else _rows(body)
        if len(rows) > 1 and not rows[-1].strip():
            rows = rows[:-1]
        for r in rows:
            pending += re.findall(r"\\label\{([^}]*)\}", r)
            if "\\nonumber" in r or "\\notag" in r:
                continue
            n += 1
            out.update({label: n for label in pending})
            pending = []
    return out


@pytest.mark.skipif(not SOURCE.exists(), reason="set ENCIRCLE_PAPER_TEX to the paper's LaTeX source")
def test_equation_numbers_match_the_source():
    src = SOURCE.read_text(encoding="utf-8", errors="replace")
    counted = _numbers(src)
    assert counted == EQUATION_NUMBERS
    assert CITATION["title"] in src
    for author in CITATION["authors"]:
        assert author in src


def test_eq_names_number_and_label():
    assert eq("eqn:controllerCJ") == f"Eq. ({EQUATION_NUMBERS['eqn:controllerCJ']}) eqn:controllerCJ"
    with pytest.raises(KeyError):
        eq("eqn:noSuchLabel")
    nums = list(EQUATION_NUMBERS.values())
    assert nums == sorted(nums) and len(set(nums)) == len(nums)
