"""What the documentation shows a run printing is what a run prints.

On the pages of :data:`PAGES`:

* every ```` ```python ```` block runs, in order, in one namespace per page (a temporary
  working directory), and a ```` ```text ```` block right after one (nothing but blank lines
  between) is its printed output, compared line by line;
* every ``$ encircle ...`` line of a ```` ```console ```` block that is followed by lines of
  output runs (``encircle.cli.main``, in that directory, ``examples/`` linked into it), and
  its output (standard output, then standard error) is compared with those lines;
* a ```` ```json ```` excerpt of a file a command wrote (:data:`JSON_FILES`) holds the file's
  keys and values, each number as printed (rounded to its digits).

A line ``...`` of an expected output stands for any number of lines (an excerpt). The
comparison is exact otherwise: a number on a page that no longer matches a run fails here,
with the output the page should show.
"""

import contextlib
import io
import json
import re
import shlex
from decimal import Decimal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

PAGES = ("getting-started.md", "results.md")
#: (page, the file its json excerpt is of, relative to the working directory)
JSON_FILES = {"getting-started.md": "out/paper-A/metrics.json"}

_FENCE = re.compile(r"^```(\w+)[^\n]*\n(.*?)^```[ \t]*$", re.M | re.S)


def blocks(text: str) -> list[tuple[str, str, str | None]]:
    """``(language, body, expected output)`` of each fenced block of a page, in order; the
    expected output is the body of a ``text`` block right after a ``python`` block (which is
    then not listed on its own), else None."""
    found = [(m.group(1), m.group(2), m.start(), m.end()) for m in _FENCE.finditer(text)]
    out, skip = [], set()
    for k, (lang, body, _, end) in enumerate(found):
        if k in skip:
            continue
        expected = None
        if lang == "python" and k + 1 < len(found):
            nlang, nbody, nstart, _ = found[k + 1]
            if nlang == "text" and not text[end:nstart].strip():
                expected = nbody
                skip.add(k + 1)
        out.append((lang, body, expected))
    return out


def matches(expected: str, actual: str) -> bool:
    """Whether ``actual`` is ``expected``, line by line, a line ``...`` standing for any
    number of lines; trailing blanks and blank lines at either end are ignored."""
    exp = [line.rstrip() for line in expected.strip("\n").splitlines()]
    act = [line.rstrip() for line in actual.strip("\n").splitlines()]
    pattern = "".join("(?:[^\n]*\n)*?" if line == "..." else re.escape(line) + "\n"
                      for line in exp)
    return re.fullmatch(pattern, "\n".join(act) + "\n") is not None


def commands(body: str) -> list[tuple[list[str], str]]:
    """``(argv, expected output)`` of each ``$ encircle ...`` line of a console block that
    is followed by output lines (a line without output is an example, not run)."""
    out, cmd, lines = [], None, []
    for line in body.splitlines() + ["$ "]:
        if line.startswith("$ "):
            if cmd is not None and lines:
                out.append((cmd, "\n".join(lines)))
            argv = shlex.split(line[2:], comments=True)
            cmd, lines = (argv[1:] if argv[:1] == ["encircle"] else None), []
        elif cmd is not None:
            lines.append(line)
    return out


def same_excerpt(excerpt, actual, where="") -> list[str]:
    """Where the parsed excerpt (numbers as :class:`~decimal.Decimal`) differs from the
    file's values: each key of the excerpt must be there, equal, a number to its digits."""
    if isinstance(excerpt, dict):
        if not isinstance(actual, dict):
            return [f"{where}: {actual!r} is not a table"]
        return [d for k, v in excerpt.items()
                for d in (same_excerpt(v, actual[k], f"{where}.{k}") if k in actual
                          else [f"{where}.{k}: not in the file"])]
    if isinstance(excerpt, Decimal):
        digits = len(excerpt.as_tuple().digits)
        ok = isinstance(actual, (int, float)) and float(f"{actual:.{digits}g}") == float(excerpt)
        return [] if ok else [f"{where}: the page has {excerpt}, the file {actual!r}"]
    return [] if excerpt == actual else [f"{where}: the page has {excerpt!r}, the file {actual!r}"]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    return tmp_path


@pytest.mark.parametrize("page", PAGES)
def test_printed_output_on_the_page_is_what_the_code_prints(page, workdir):
    from encircle.cli import main

    text = (DOCS / page).read_text(encoding="utf-8")
    ns: dict = {}
    checked, wrong = 0, []
    for lang, body, expected in blocks(text):
        if lang == "python":
            if re.match(r"# (\w+)\.py\n", body):  # a module of the reader's: not run here
                continue
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                exec(compile(body, page, "exec"), ns)
            if expected is not None:
                checked += 1
                if not matches(expected, buf.getvalue()):
                    wrong.append(f"{body.strip()}\n--- the page shows ---\n{expected}"
                                 f"--- it prints ---\n{buf.getvalue()}")
        elif lang == "console":
            for argv, expected in commands(body):
                out, err = io.StringIO(), io.StringIO()
                with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                    main(argv)
                checked += 1
                got = out.getvalue() + err.getvalue()
                if not matches(expected, got):
                    wrong.append(f"$ encircle {shlex.join(argv)}\n--- the page shows ---\n"
                                 f"{expected}\n--- it prints ---\n{got}")
        elif lang == "json" and page in JSON_FILES:
            excerpt = json.loads(body, parse_float=Decimal)
            actual = json.loads((workdir / JSON_FILES[page]).read_text(encoding="utf-8"))
            checked += 1
            wrong += same_excerpt(excerpt, actual, JSON_FILES[page])
    assert checked, f"{page}: no output to compare"
    assert not wrong, "\n\n".join(wrong)


# ---------------------------------------------------------------- the comparison itself
def test_blocks_pair_a_python_block_with_the_output_right_after_it():
    text = ("```python\nprint(1)\n```\n\n```text\n1\n```\n\nprose\n\n```python\nx = 2\n```\n"
            "\nprose\n\n```text\nnot an output\n```\n")
    assert blocks(text) == [("python", "print(1)\n", "1\n"), ("python", "x = 2\n", None),
                            ("text", "not an output\n", None)]


def test_ellipsis_lines_match_any_lines_and_nothing_else_is_loose():
    assert matches("a\n...\nd\n", "a\nb\nc\nd\n")
    assert matches("a\n...\nd", "a\nd")
    assert not matches("a\nd", "a\nb\nd")
    assert not matches("12.2 s", "12.3 s")
    assert not matches("a.b", "axb")  # the text is literal, not a pattern


def test_console_commands_with_output_are_run_the_others_are_examples():
    body = ("$ make test\n$ encircle validate x.toml   # a comment\n"
            "$ encircle run a.toml --out 'o 1'\nline 1\n...\n$ encircle reproduce\n")
    assert commands(body) == [(["run", "a.toml", "--out", "o 1"], "line 1\n...")]


def test_a_json_excerpt_is_compared_to_its_digits():
    excerpt = json.loads('{"a": {"x": 1.89e-07, "s": "u"}, "n": null, "t": 150.0}',
                         parse_float=Decimal)
    assert same_excerpt(excerpt, {"a": {"x": 1.8935e-07, "s": "u", "y": 3}, "n": None,
                                  "t": 150.0}) == []
    assert same_excerpt(excerpt, {"a": {"x": 1.8849e-07, "s": "u"}, "n": None, "t": 150.0})
    assert same_excerpt(excerpt, {"a": {"x": 1.89e-07}, "n": None, "t": 150.0})  # no "s"
