"""The documentation site: it builds in strict mode (no broken link or reference, every API page
generated from the docstrings), and every Python snippet of its pages runs, printing what the page
shows after it (the README's snippets are run by tests/test_examples.py)."""

from __future__ import annotations

import contextlib
import io
import os
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md"))
NOT_RUN = "<!-- snippet: not run"
BLOCK = re.compile(
    r"(<!-- snippet: not run[^\n]*-->\n)?```python\n(.*?)```(\s*```text\n(.*?)```)?", re.S
)


def test_the_site_builds_in_strict_mode(tmp_path):
    mkdocs = Path(sys.executable).parent / "mkdocs"
    done = subprocess.run(
        [str(mkdocs), "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env=os.environ | {"NO_MKDOCS_2_WARNING": "1"},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text(encoding="utf-8")
    for name in ("check_task", "CollisionAvoidance", "RobotModel", "Controller"):
        assert name in api, name


@pytest.mark.parametrize(
    "page", [p for p in PAGES if "```python" in p.read_text()], ids=lambda p: p.name
)
def test_every_snippet_runs_and_prints_what_the_page_shows(page):
    namespace: dict[str, object] = {"__name__": "__docs__"}
    ran = 0
    for found in BLOCK.finditer(page.read_text(encoding="utf-8")):
        skip, code, _, shown = found.groups()
        compiled = compile(code, f"{page.name}", "exec")
        if skip:
            continue
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compiled, namespace)
        ran += 1
        if shown is not None:
            assert out.getvalue().strip() == shown.strip(), (
                f"{page.name}: printed\n{out.getvalue()}"
            )
    assert ran


def test_the_concepts_figures_are_generated_and_committed(tmp_path, capsys):
    """docs/generate_concepts.py writes every figure of docs/concepts.md (PNGs, from taskstack's
    own activation functions and a short run); the committed ones exist and the page shows them."""
    script = runpy.run_path(str(ROOT / "docs" / "generate_concepts.py"))
    assert script["main"](["--out", str(tmp_path)]) == 0
    names = script["NAMES"]
    printed = capsys.readouterr().out
    page = (ROOT / "docs" / "concepts.md").read_text(encoding="utf-8")
    for name in names:
        written = tmp_path / name
        assert written.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert written.stat().st_size > 5_000, name  # a drawn figure, not an empty canvas
        assert f"wrote {written}" in printed
        assert (ROOT / "docs" / "figures" / "concepts" / name).is_file(), f"{name} not committed"
        assert f"](figures/concepts/{name})" in page, f"concepts.md does not show {name}"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)


def _statistics():
    """docs/generate_statistics.py as a module (its globals patchable)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "generate_statistics", ROOT / "docs" / "generate_statistics.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_the_statistics_of_paper_md_are_those_of_the_committed_sweeps(tmp_path):
    """Every study's table is committed with all its points, and the tables of docs/paper.md are
    exactly what docs/generate_statistics.py builds from them; the page shows its figures."""
    import shutil

    from taskstack.sweep import parse_axes, points

    stats = _statistics()
    for study in stats.STUDIES.values():
        expected = points(parse_axes(study.axes), seeds=study.seeds)
        got = stats.rows(study.name)
        assert [int(r["point"]) for r in got] == [p.index for p in expected], study.name
        for row, point in zip(got, expected, strict=True):
            assert all(row[k] == v for k, v in point.params.items()), study.name
    page = tmp_path / "paper.md"
    shutil.copyfile(stats.PAPER_MD, page)
    stats.update_tables(page)
    assert page.read_text(encoding="utf-8") == stats.PAPER_MD.read_text(encoding="utf-8")
    shown = stats.PAPER_MD.read_text(encoding="utf-8")
    for name in ("field.png", "claims.png"):
        assert (stats.FIGURES / name).is_file() and f"](figures/statistics/{name})" in shown


def test_the_claims_are_judged_from_a_runs_row():
    """A limit crossed, a turn beyond the first in a buffer, an orientation lost or a torque step
    of a newton-metre fail their claims; a claim that does not apply (a limit in 6.2, a rejoining
    in a run no constraint let go of) is None."""
    stats = _statistics()
    claims = {c.header: c for c in stats.CLAIMS}
    row = {"measured/ringing_all": 1.0, "measured/limit_margin_all": -0.01,
           "measured/orientation_error_max": 2e-3, "max_torque_step": 0.5,
           "measured/error_after": None}  # fmt: skip
    assert claims["no ringing in a buffer"].holds(row, "paper_6_1_joint_limit") is False
    assert claims["no ringing in a buffer"].holds(row | {"measured/ringing_all": 0.0}, "x")
    assert claims["limits kept"].holds(row, "paper_6_1_joint_limit") is False
    assert claims["limits kept"].holds(row, "paper_6_2_singularity") is None
    assert claims["orientation held (< 1 mrad)"].holds(row, "paper_6_2_singularity") is False
    assert claims["torque step < 1 N·m"].holds(row, "paper_6_2_singularity") is True
    assert claims["rejoins its path (< 1 mm)"].holds(row, "paper_6_1_joint_limit") is None
    assert claims["tracks across u (< 1 mm)"].holds(row, "paper_6_2_singularity") is None


def test_a_study_runs_resumes_and_is_copied_to_the_docs(tmp_path, monkeypatch, capsys):
    """run_study sweeps, copies results.csv under the docs' statistics folder, and skips the
    points it has when run again."""
    stats = _statistics()
    monkeypatch.setattr(stats, "FIGURES", tmp_path / "statistics")
    study = stats.Study("tiny", "paper_6_1_beyond_range", "arm6",
                        ("start_spread=0.15", "duration=0.1"), seeds=2)  # fmt: skip
    stats.run_study(study, tmp_path / "work", "local", 1)
    stats.run_study(study, tmp_path / "work", "local", 1)
    out = capsys.readouterr().out
    assert "tiny: 2 points (2 run now, 0 not ok)" in out
    assert "tiny: 2 points (0 run now, 0 not ok)" in out
    table = stats.load_rows(tmp_path / "statistics" / "tiny.csv")
    assert [r["seed"] for r in table] == ["0", "1"]
    measured = [{k: v for k, v in r.items() if k.startswith("measured/")} for r in table]
    assert measured[0] and measured[0] != measured[1]  # two seeds, two starts, two runs
