"""Every ```python block of README.md and docs/*.md runs as written.

The files are found when the tests are collected, so a page added under ``docs/`` is covered
with no change here. Each block runs on its own, in a fresh Python process started in an empty
temporary folder (whatever it writes lands there), with a timeout; it passes when the process
exits with status 0.

Markers, on the block's first line:

- ``# template: not run`` -- a skeleton to copy (it names classes or files the reader is to
  write), shown but not run; the test is reported as skipped.
- ``# slow: <why>`` -- a block that takes more than a few seconds by its nature (a training
  run, a sweep); it runs only in the slow tier (``-m slow``), with a 30-minute timeout, and
  the marker says why it is long.

Every other block must finish within ``TIMEOUT_S`` on a CPU machine.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 120.0
"""Per ordinary block: seconds, with room for a loaded shared machine (they take a few)."""
SLOW_TIMEOUT_S = 1800.0
TEMPLATE_MARKER = "# template: not run"
SLOW_MARKER = "# slow:"
FENCE_OPEN = re.compile(r"^(\s*)```python\s*$")


@dataclass(frozen=True)
class Snippet:
    path: Path
    line: int
    """1-based line of the opening fence."""
    code: str

    @property
    def id(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"

    @property
    def first_line(self) -> str:
        lines = self.code.strip().splitlines()
        return lines[0].strip() if lines else ""


def doc_files(root: Path = ROOT) -> list[Path]:
    """README.md and every docs/*.md that exists now."""
    files = [root / "README.md"] if (root / "README.md").is_file() else []
    return files + sorted((root / "docs").glob("*.md"))


def extract_snippets(path: Path) -> list[Snippet]:
    """The ```python fenced blocks of one Markdown file, de-indented by their fence's indent."""
    out: list[Snippet] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        match = FENCE_OPEN.match(lines[i])
        if match is None:
            i += 1
            continue
        indent, start, body = len(match.group(1)), i + 1, []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i][indent:] if lines[i][:indent].isspace() else lines[i])
            i += 1
        if i == len(lines):
            raise ValueError(f"{path}:{start}: a ```python block is never closed")
        out.append(Snippet(path, start, "\n".join(body) + "\n"))
        i += 1
    return out


def collect() -> list[pytest.param]:
    params = []
    for path in doc_files():
        for snippet in extract_snippets(path):
            marks: list[pytest.MarkDecorator] = []
            if snippet.first_line == TEMPLATE_MARKER:
                marks.append(pytest.mark.skip(reason="a template (marked '# template: not run')"))
            elif snippet.first_line.startswith(SLOW_MARKER):
                marks.append(pytest.mark.slow)
            params.append(pytest.param(snippet, id=snippet.id, marks=marks))
    return params


def run_snippet(snippet: Snippet, cwd: Path, timeout_s: float) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
    script = cwd / "snippet.py"
    script.write_text(snippet.code, encoding="utf-8")
    return subprocess.run(
        [sys.executable, str(script)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


@pytest.mark.parametrize("snippet", collect())
def test_snippet_runs(snippet: Snippet, tmp_path: Path) -> None:
    slow = snippet.first_line.startswith(SLOW_MARKER)
    timeout_s = SLOW_TIMEOUT_S if slow else TIMEOUT_S
    try:
        proc = run_snippet(snippet, tmp_path, timeout_s)
    except subprocess.TimeoutExpired:
        pytest.fail(
            f"{snippet.id} ran past {timeout_s:.0f} s: make it shorter, or mark it "
            f"'{SLOW_MARKER} <why>' as its first line"
        )
    assert proc.returncode == 0, (
        f"{snippet.id} exited with {proc.returncode}:\n{proc.stderr[-4000:]}"
    )


def test_extraction_finds_blocks_and_markers(tmp_path: Path) -> None:
    """The extractor reads fences as Markdown does: indented ones (in lists) de-indented,
    other languages left out, an unclosed block refused."""
    page = tmp_path / "page.md"
    page.write_text(
        "text\n```python\nprint(1)\n```\n```bash\nls\n```\n"
        "- item\n\n  ```python\n  # template: not run\n  x = 1\n  ```\n"
    )
    snippets = extract_snippets(page)
    assert [s.code for s in snippets] == ["print(1)\n", "# template: not run\nx = 1\n"]
    assert [s.line for s in snippets] == [2, 10]
    assert snippets[1].first_line == TEMPLATE_MARKER
    (tmp_path / "bad.md").write_text("```python\nprint(1)\n")
    with pytest.raises(ValueError, match="never closed"):
        extract_snippets(tmp_path / "bad.md")


def test_a_failing_or_hanging_snippet_fails(tmp_path: Path) -> None:
    """What the runner counts as failure: a non-zero exit and a timeout."""
    bad = Snippet(ROOT / "README.md", 1, "raise SystemExit(3)\n")
    assert run_snippet(bad, tmp_path, 60.0).returncode == 3
    hang = Snippet(ROOT / "README.md", 1, "import time\ntime.sleep(30)\n")
    with pytest.raises(subprocess.TimeoutExpired):
        run_snippet(hang, tmp_path, 1.0)
