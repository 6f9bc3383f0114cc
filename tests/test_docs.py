"""The docs are true to the code: generated pages current, a picture of every variant, a short
README, and no text that narrates the project's own work history."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from formation_env.variants import VARIANTS

ROOT = Path(__file__).resolve().parents[1]
NARRATION = re.compile(r"issue[ -]?\d+|\bsittings?\b|\b(first|second|third|fourth|fifth|sixth|this|next|that) "
                       r"session\b", re.I)


def _user_facing() -> list[Path]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    for room in ("formation_env", "baselines", "training", "benchmarks", "examples"):
        files += sorted(p for p in (ROOT / room).rglob("*") if p.suffix in (".py", ".yaml", ".md")
                        and "__pycache__" not in p.parts)
    return files


def test_the_generated_variant_pages_are_current():
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "gen" / "pages.py"), "--check"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("name", list(VARIANTS))
def test_every_registered_variant_has_a_picture_and_a_page(name):
    assert (ROOT / "docs" / "variants" / f"{name}.png").is_file(), f"formation-env render --variants {name}"
    page = (ROOT / "docs" / "variants" / f"{name}.md").read_text()
    assert f"({name}.png)" in page and "## Version history" in page
    assert f"variants/{name}.md" in (ROOT / "mkdocs.yml").read_text()


def test_the_readme_fits_on_a_page():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


def test_no_user_facing_text_narrates_the_work_history():
    found = []
    for path in _user_facing():
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if NARRATION.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert found == []


def test_the_narration_check_sees_what_it_must():
    for text in ("as in issue 14 §5", "the issue-11 targets", "(the fifth session)", "one sitting"):
        assert NARRATION.search(text), text
    assert not NARRATION.search("each Ray node runs in a session of its own (setsid)")


def test_the_docs_quote_the_stored_reference_table():
    table = (ROOT / "benchmarks" / "reference_scores.md").read_text().strip()
    assert table in (ROOT / "docs" / "benchmarking.md").read_text()


def test_the_docs_quote_the_stored_reproduction_table():
    table = (ROOT / "docs" / "reproduction" / "scores.md").read_text().strip()
    page = (ROOT / "docs" / "reproduction.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| ") and "---" not in line][1:]
    missing = [r for r in rows if r not in page]
    assert missing == [], "docs/reproduction.md quotes an older scores.md"


def test_no_two_pages_share_a_url():
    """``x.md`` and ``x/index.md`` both become ``x/``: MkDocs keeps one of them silently."""
    docs = ROOT / "docs"
    clashes = [str(p.relative_to(docs)) for p in docs.rglob("*.md")
               if p.name != "index.md" and (p.with_suffix("") / "index.md").is_file()]
    assert clashes == []
