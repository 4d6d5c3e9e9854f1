"""The README's Python example runs as written (so the README stays true)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert blocks, "README has a Python example"
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, str(README), "exec"), {"__name__": "readme"})
    assert (tmp_path / "sample_filled.c3d").stat().st_size > 0


def test_readme_quick_start_matches_ci() -> None:
    text = README.read_text(encoding="utf-8")
    quick = text.split("## Quick start", 1)[1].split("##", 1)[0]
    commands = re.findall(r"```bash\n(.*?)```", quick, re.S)[0].strip().splitlines()
    assert len(commands) == 2 and commands[0].endswith("rankfill demo")
    ci = (README.parent / ".ci" / "run").read_text(encoding="utf-8")
    assert commands[1] in ci.splitlines(), "CI runs the README's test command exactly"


def test_every_public_name_has_a_numpy_style_docstring() -> None:
    # FillReport, CleanReport, GapTable, available_methods and write had one line or no
    # Parameters section; the README points at them as the API.
    import inspect

    import rankfill

    def sections(obj: object) -> set[str]:
        doc = inspect.getdoc(obj) or ""
        return set(re.findall(r"^(\w+)\n-{3,}$", doc, re.M))

    for name in rankfill.__all__:
        if name == "__version__":
            continue
        obj = getattr(rankfill, name)
        assert (inspect.getdoc(obj) or "").strip(), name
        if isinstance(obj, type) and issubclass(obj, Exception):
            continue  # a sentence; FormatError's arguments have their section
        if isinstance(obj, type):
            assert sections(obj) & {"Attributes", "Parameters"}, name
        else:
            assert {"Parameters", "Returns"} <= sections(obj), name
