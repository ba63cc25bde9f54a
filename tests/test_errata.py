"""The paper's equation numbers and the errata data: consistent, complete, selectable.

If ``ENCIRCLE_PAPER_TEX`` names the paper's LaTeX source, the equation numbers are also
recounted from it by a separate, minimal parser.
"""

import os
import re

import pytest

import encircle
from encircle.paper import equations, errata
from encircle.paper.equations import EQUATIONS, cite, equation_number
from encircle.errors import ValidationError


def test_numbers_increase_in_paper_order_and_cover_62_displays():
    eqs = list(EQUATIONS.values())
    for a, b in zip(eqs, eqs[1:]):
        assert b.number > a.last, (a.label, b.label)
    assert eqs[0].number == 1 and eqs[-1].last == 62
    assert all(e.last >= e.number for e in eqs)


def test_theorem_1_cites_the_model_as_equations_5_to_7():
    # Theorem 1: "governed by the dynamics in Equations (5)-(7)"
    assert equation_number("eqn:model") == "(5)-(7)"
    assert equation_number("eqn:controllerCJ") == "(14)"
    assert cite("eqn:adj") == "Eq. (3) (eqn:adj)"


def test_every_label_the_code_cites_has_a_number():
    src = os.path.join(os.path.dirname(encircle.__file__))
    cited = set()
    for root, _, files in os.walk(src):
        for f in files:
            if f.endswith(".py"):
                text = open(os.path.join(root, f), encoding="utf-8").read()
                cited |= set(re.findall(r"\b((?:eqn|ineq):[A-Za-z0-9_]+)", text))
    missing = sorted(c for c in cited if c not in EQUATIONS)
    assert not missing, missing


def test_unknown_label_is_a_validation_error():
    with pytest.raises(ValidationError, match="label"):
        equation_number("eqn:nope")


def test_decisions_are_numbered_and_each_has_a_default():
    assert [d.number for d in errata.DECISIONS] == list(range(1, len(errata.DECISIONS) + 1))
    assert len({d.key for d in errata.DECISIONS}) == len(errata.DECISIONS)
    for d in errata.DECISIONS:
        assert d.paper and d.problem and d.decision and d.options
        assert sum(o.default for o in d.options) == 1, d.key
        assert all(lbl in EQUATIONS for lbl in d.equations)
    assert errata.decision(3) is errata.decision("neighbour-accel")
    with pytest.raises(ValidationError):
        errata.decision(99)


def test_errata_refer_to_nothing_outside_the_project():
    for d in errata.DECISIONS:
        text = " ".join([d.paper, d.problem, d.decision] + [o.what + o.api + o.file for o in d.options])
        assert "NOTES" not in text and "/work" not in text


def test_options_name_real_choices():
    from encircle.model.laws import NEIGHBOUR_MODES
    opts = {o.name for o in errata.decision("neighbour-accel").options}
    assert opts == set(NEIGHBOUR_MODES)
    readings = {o.name for o in errata.decision("manoeuvre").options} - {"other motions"}
    for r in readings:
        encircle.model.targets.PaperManeuver(r)  # each reading is accepted
    from encircle.paper.analysis import GAIN_READINGS_1D
    assert {o.name for o in errata.decision("gains-1d").options} - {"any"} == set(GAIN_READINGS_1D)


# ------------------------------------------------------------------ optional: recount from the source
_NUMBERED = ("equation", "align", "eqnarray", "gather", "multline")


def _recount(tex):
    tex = re.sub(r"(?<!\\)%.*", "", tex)
    env_re = re.compile(r"\\begin\{(%s)(\*?)\}(.*?)\\end\{\1\2\}" % "|".join(_NUMBERED), re.S)
    labels, num = {}, 0
    for m in env_re.finditer(tex):
        name, star, body = m.groups()
        # blank out nested environments (arrays) so their row breaks do not count
        flat = body
        while True:
            new = re.sub(r"\\begin\{(\w+)\}((?:(?!\\begin\{).)*?)\\end\{\1\}",
                         lambda k: "#" * len(k.group(0)) if "\\label" not in k.group(0) else k.group(0),
                         flat, flags=re.S)
            if new == flat:
                break
            flat = new
        rows = [flat] if name in ("equation", "multline") else flat.split("\\\\")
        nums = []
        for row in rows:
            numbered = not star and "\\nonumber" not in row and "\\notag" not in row
            num += numbered
            nums.append(num if numbered else None)
        for i, row in enumerate(rows):
            for lab in re.findall(r"\\label\{([^}]*)\}", row):
                shown = nums[i] or next(x for x in nums[i:] if x)
                labels[lab] = shown
    return labels, num


@pytest.mark.skipif(not os.environ.get("ENCIRCLE_PAPER_TEX"), reason="set ENCIRCLE_PAPER_TEX to the paper's LaTeX source")
def test_numbers_match_a_recount_of_the_source():
    labels, total = _recount(open(os.environ["ENCIRCLE_PAPER_TEX"], encoding="utf-8").read())
    assert total == 62
    assert {k: v for k, v in labels.items() if k.startswith(("eqn:", "ineq:"))} == \
        {k: e.number for k, e in EQUATIONS.items()}
