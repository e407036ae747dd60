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
