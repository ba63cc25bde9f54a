"""Degenerate formations are refused, naming the key that made their slots coincide (issue
29): explicit offsets, angles equal modulo 2 pi, and a delta or a spacing so small that the
slots round to one point; the formations of the paper and of large swarms are not."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from encircle.cli import main
from encircle.errors import ValidationError
from encircle.model.formation import COINCIDE_RTOL, Formation, coinciding

TWO_PI = 2 * math.pi

#: each way slots can coincide -> (how to build it, the key named)
DEGENERATE = {
    "offsets repeated": (lambda: Formation(4, offsets=[[0, 100], [100, 0], [0, 100], [-100, 0]]),
                         "formation.offsets"),
    "offsets all at the target": (lambda: Formation(2, offsets=[[0, 0], [0, 0]]), "formation.offsets"),
    "offsets within the tolerance": (
        lambda: Formation(3, offsets=[[100, 0], [100 + 1e-8, 0], [0, 100]]), "formation.offsets"),
    "angles repeated": (lambda: Formation(3, angles=[0.0, 1.0, 1.0]), "formation.angles"),
    "angles one turn apart": (lambda: Formation(3, angles=[0.0, 2.0, TWO_PI]), "formation.angles"),
    "angles two turns apart": (lambda: Formation(4, angles=[0.5, 1.0, 2.0, 0.5 - 2 * TWO_PI]),
                               "formation.angles"),
    "a delta that rounds the polygon away": (lambda: Formation(64, delta=5e-324), "formation.delta"),
    "a lattice spacing that collapses": (lambda: Formation.lattice(12, spacing=5e-324),
                                         "formation.spacing"),
    "a rings spacing that collapses": (lambda: Formation.rings(100, spacing=1e-322),
                                       "formation.spacing"),
    "a large swarm with two slots alike": (
        lambda: Formation(200, offsets=np.vstack([Formation.lattice(199, 10.0).offsets,
                                                  Formation.lattice(199, 10.0).offsets[150]])),
        "formation.offsets"),
}


@pytest.mark.parametrize("what", list(DEGENERATE))
def test_coinciding_slots_are_refused_naming_the_key(what):
    build, key = DEGENERATE[what]
    with pytest.raises(ValidationError) as e:
        build()
    assert e.value.field == key and "coincide" in str(e.value), str(e.value)


#: formations that must stay accepted
DISTINCT = {
    "the paper's square": lambda: Formation(4, delta=100.0),
    "one UAV": lambda: Formation(1, offsets=[[0.0, 0.0]]),
    "slots just beyond the tolerance": lambda: Formation(2, offsets=[[100, 0], [100 + 1e-6, 0]]),
    "a tiny formation": lambda: Formation(3, delta=1e-6),
    "16384 UAVs on a lattice": lambda: Formation.lattice(16384, 10.0),
    "16384 UAVs on rings": lambda: Formation.rings(16384, 10.0, first_radius=50.0),
    "a slot at the target": lambda: Formation(3, offsets=[[0, 0], [100, 0], [0, 100]]),
}


@pytest.mark.parametrize("what", list(DISTINCT))
def test_distinct_slots_are_accepted(what):
    f = DISTINCT[what]()
    assert coinciding(f.offsets) is None


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 80), scale=st.sampled_from([1e-3, 1.0, 100.0, 1e6]),
       seed=st.integers(0, 2**32 - 1), copy=st.booleans())
def test_refused_exactly_when_two_slots_are_closer_than_the_tolerance(n, scale, seed, copy):
    """Property: offsets are accepted iff no two lie within COINCIDE_RTOL of the largest
    |P_i| (brute force over every pair); a repeated row is always refused."""
    rng = np.random.default_rng(seed)
    off = rng.uniform(-scale, scale, (n, 2))
    if copy:
        i, j = rng.choice(n, 2, replace=False)
        off[j] = off[i]
    size = np.max(np.hypot(off[:, 0], off[:, 1]))
    d = np.hypot(*(off[:, None, :] - off[None, :, :]).transpose(2, 0, 1))
    close = [(a, b) for a in range(n) for b in range(a + 1, n) if d[a, b] <= COINCIDE_RTOL * size]
    nearest = min(((a, b) for a in range(n) for b in range(a + 1, n)), key=lambda p: d[p])
    assert coinciding(off) == (nearest if close else None)  # the closest pair is named
    if close:
        with pytest.raises(ValidationError, match="formation.offsets"):
            Formation(n, offsets=off)
    else:
        Formation(n, offsets=off)


ROWS = ("initial = [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, 0.8], [-1.4, 133.5, 9.0, 1.6], "
        "[3.8, 103.1, 9.5, 2.4]]\n")


@pytest.mark.parametrize("table,key", [
    ("offsets = [[0.0, 100.0], [100.0, 0.0], [0.0, 100.0], [-100.0, 0.0]]", "formation.offsets"),
    ("angles = [0.0, 1.0, 2.0, 6.283185307179586]", "formation.angles"),
    ('kind = "lattice"\nspacing = 1e-322', "formation.spacing"),
    ('kind = "rings"\nspacing = 1e-322', "formation.spacing"),
])
def test_a_file_with_coinciding_slots_is_one_line_naming_the_key(tmp_path, capsys, table, key):
    f = tmp_path / "s.toml"
    initial = ROWS if "kind" not in table else "[initial]\nn = 100\nrelative_to = \"slots\"\n"
    f.write_text(initial + "[formation]\n" + table + "\n")
    assert main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{f}: {key} = ") and "coincide" in err and len(err.splitlines()) == 1
