"""The documents: every relative link resolves, and every generated table matches the report's CSVs.

The tables and quoted numbers of README.md and docs/*.md are rendered by scripts/doc_tables.py from
results/report/*.csv (and checks/*/report/*.csv); a document edited by hand, or a report rebuilt
without re-rendering the documents, fails here.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "doc_tables.py"
LINK = re.compile(r"\]\(([^)\s]+)\)|<img [^>]*src=\"([^\"]+)\"")


def _doc_tables():
    spec = importlib.util.spec_from_file_location("doc_tables", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _relative_links(path: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)  # code blocks hold no links
    targets = [a or b for a, b in LINK.findall(text)]
    return [t for t in targets if not re.match(r"[a-z]+:", t) and not t.startswith("#")]


DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_points_to_an_existing_file(document: Path) -> None:
    missing = [
        target for target in _relative_links(document) if not (document.parent / target.split("#")[0]).exists()
    ]
    assert missing == []


def test_the_readme_has_links_and_figures_to_check() -> None:
    """The link check above reads Markdown links and <img> tags: the README has both."""
    links = _relative_links(ROOT / "README.md")
    assert "docs/results.md" in links
    assert any(link.endswith(".png") for link in links)


def test_the_readme_is_at_most_300_lines() -> None:
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300


def test_every_generated_block_matches_the_report_csvs() -> None:
    doc_tables = _doc_tables()
    stale = [line for path in doc_tables.documents(ROOT) for line in doc_tables.stale_blocks(ROOT, path)]
    assert stale == []


def test_the_documents_have_generated_tables() -> None:
    text = (ROOT / "docs" / "results.md").read_text()
    assert text.count("<!-- table: ") >= 10
    assert "<!-- value: " in (ROOT / "README.md").read_text()


def _copy_of_the_documents(tmp_path: Path) -> Path:
    """A repository root with the documents and the CSVs their blocks read, nothing else."""
    for path in [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]:
        target = tmp_path / path.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, target)
    checks = [*(ROOT / "checks").glob("*/report/*.csv"), *(ROOT / "checks").glob("*/*.csv")]
    for csv in [*(ROOT / "results" / "report").glob("*.csv"), *checks]:
        target = tmp_path / csv.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(csv, target)
    return tmp_path


@pytest.mark.slow
def test_a_number_edited_by_hand_is_found_and_rewritten(tmp_path: Path) -> None:
    root = _copy_of_the_documents(tmp_path)
    results = root / "docs" / "results.md"
    text = results.read_text()
    block = text.index("<!-- table: table1.csv; where group=paper/jax env_id=CartPole-v1")
    cell = text.index("272.5 [246.1, 295.7]", block)  # CartPole constant, mean over training episodes
    results.write_text(text[:cell] + "282.5" + text[cell + len("272.5") :])

    check = subprocess.run(
        [sys.executable, str(SCRIPT), "--check", "--root", str(root)], capture_output=True, text=True
    )
    assert check.returncode == 1
    stale = check.stdout.splitlines()
    assert len(stale) == 1
    assert stale[0].startswith(f"stale: docs/results.md:{text.count(chr(10), 0, block) + 1}: table: table1.csv")

    rewrite = subprocess.run([sys.executable, str(SCRIPT), "--root", str(root)], capture_output=True, text=True)
    assert rewrite.returncode == 0 and rewrite.stdout.strip() == "rewrote docs/results.md"
    assert results.read_text() == text
    assert subprocess.run([sys.executable, str(SCRIPT), "--check", "--root", str(root)]).returncode == 0


def test_an_inline_value_edited_by_hand_is_stale(tmp_path: Path) -> None:
    doc_tables = _doc_tables()
    root = _copy_of_the_documents(tmp_path)
    readme = root / "README.md"
    readme.write_text(readme.read_text().replace("-->+10.4 [+6.2, +14.4]<!--", "-->+12.4 [+6.2, +14.4]<!--"))
    stale = doc_tables.stale_blocks(root, readme)
    assert len(stale) == 1 and "value: versus_constant.csv" in stale[0]


def test_a_changed_csv_makes_its_blocks_stale(tmp_path: Path) -> None:
    """The other direction: the report is rebuilt with another number, the documents are not."""
    doc_tables = _doc_tables()
    root = _copy_of_the_documents(tmp_path)
    csv = root / "results" / "report" / "versus_constant.csv"
    frame = doc_tables.pd.read_csv(csv)
    row = (frame.group == "schedules/jax") & (frame.env_id == "Pendulum-v0") & (frame.metric == "mean_all")
    frame.loc[row & (frame.schedule == "kl-adaptive"), "difference"] += 1.0
    frame.to_csv(csv, index=False)
    stale = [line for path in doc_tables.documents(root) for line in doc_tables.stale_blocks(root, path)]
    assert any(line.startswith("README.md:") for line in stale)
    assert any(line.startswith("docs/results.md:") for line in stale)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("nowhere.csv; columns a", "no such file"),
        ("verdicts.csv; where planet=mars; columns claim", "column 'planet'"),
        ("verdicts.csv; where group=nothing/jax; columns claim", "no row matches"),
        ("verdicts.csv; where group=paper/jax; columns {planet}", "column 'planet'"),
        ("verdicts.csv; where group=paper/jax; rows claim; pivot env_id; cell {verdict}", "filter further"),
        ("verdicts.csv; where group=paper/jax; rows claim; pivot env_id; cell {verdict}; n={n}", "unknown clause"),
    ],
)
def test_a_bad_spec_is_an_error_that_names_what_is_missing(spec: str, message: str) -> None:
    doc_tables = _doc_tables()
    with pytest.raises(doc_tables.SpecError, match=message):
        doc_tables.render_table(ROOT, spec)


def test_a_value_needs_exactly_one_row() -> None:
    doc_tables = _doc_tables()
    with pytest.raises(doc_tables.SpecError, match="exactly one"):
        doc_tables.render_value(ROOT, "verdicts.csv; where group=paper/jax; {verdict}")
    one = "versus_constant.csv; where group=schedules/jax env_id=Pendulum-v0 metric=mean_all schedule=kl-adaptive"
    assert doc_tables.render_value(ROOT, one + "; {n} seeds") == "10 seeds"
