"""tools/figures.py: the README's generated tables are found, compared and rewritten."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import figures

TABLE = ["| a | b |", "|---|---|", "| 1 | 2 |", "| 3 | 4 |"]


def repo(
    tmp_path: Path, readme_rows: list[str], generated: list[str] | None = None
) -> str:
    gen = tmp_path / "docs" / "generated"
    gen.mkdir(parents=True)
    header = figures.HEADER.format(command="dmpwalk x", data="")
    (gen / "t.md").write_text("\n".join([header, *(generated or TABLE)]) + "\n")
    return "\n".join(
        [
            "# Title",
            "",
            "<!-- generated: docs/generated/t.md (make figures) -->",
            *readme_rows,
            "<!-- end generated -->",
            "",
            "after",
        ]
    )


def test_a_matching_block_passes(tmp_path):
    assert figures.check(repo(tmp_path, TABLE), tmp_path) == []


def test_a_differing_row_is_named_with_its_table(tmp_path):
    edited = [*TABLE[:3], "| 3 | 5 |"]
    problems = figures.check(repo(tmp_path, edited), tmp_path)
    assert len(problems) == 1
    p = problems[0]
    assert "table docs/generated/t.md, row 4 differs" in p
    assert "README:    | 3 | 5 |" in p and "generated: | 3 | 4 |" in p
    assert p.startswith("README.md line 3:")


def test_a_missing_or_extra_row_is_named(tmp_path):
    problems = figures.check(repo(tmp_path, TABLE[:3]), tmp_path)
    assert "row 4 differs" in problems[0] and "README:    (missing)" in problems[0]


def test_a_generated_file_not_embedded_and_a_missing_source_are_errors(tmp_path):
    readme = repo(tmp_path, TABLE)
    (tmp_path / "docs" / "generated" / "other.md").write_text("| x |\n|---|\n")
    problems = figures.check(readme, tmp_path)
    assert problems == [
        "docs/generated/other.md is not embedded in README.md (add its markers)"
    ]
    gone = readme.replace("generated/t.md", "generated/gone.md")
    problems = figures.check(gone, tmp_path)
    assert any("docs/generated/gone.md does not exist" in p for p in problems), problems


def test_unbalanced_markers_name_their_line(tmp_path):
    readme = repo(tmp_path, TABLE).replace(figures.END, "")
    with pytest.raises(
        figures.CheckError, match="line 3: docs/generated/t.md's block has no end"
    ):
        figures.check(readme, tmp_path)
    with pytest.raises(figures.CheckError, match="line 2: .* without a block"):
        figures.blocks("text\n" + figures.END + "\n")


def test_embed_rewrites_the_block_and_then_it_agrees(tmp_path):
    readme = repo(tmp_path, ["| old |", "|---|"])
    new = figures.embed(readme, tmp_path)
    assert figures.check(new, tmp_path) == []
    assert new.splitlines()[3:7] == TABLE
    assert new.splitlines()[-1] == "after"


def test_tables_are_found_in_markdown():
    text = "intro\n\n| h |\n|---|\n| r |\n\nnot | a table\n| x | y |\n| --- | ---: |\n"
    assert figures.md_tables(text) == [
        ["| h |", "|---|", "| r |"],
        ["| x | y |", "| --- | ---: |"],
    ]


def test_the_committed_readme_agrees_with_docs_generated():
    """What `make test` checks: the README's and docs/'s tables are the committed generated
    ones, and every generated file is embedded in one of them."""
    readme = figures.README.read_text(encoding="utf-8")
    assert figures.blocks(readme), "README.md has no generated tables"
    others = figures.documents()
    assert all(figures.blocks(t, n) for n, t in others.items()), list(others)
    assert figures.check(readme, figures.ROOT, others) == []


def test_a_block_of_another_document_is_checked_and_named(tmp_path):
    readme = repo(tmp_path, TABLE)
    header = figures.HEADER.format(command="tools/x.py --report d", data="")
    (tmp_path / "docs" / "generated" / "u.md").write_text(
        "\n".join([header, *TABLE]) + "\n"
    )
    doc = "\n".join(
        [
            "# Doc",
            "<!-- generated: docs/generated/u.md (make figures) -->",
            *TABLE[:3],
            "| 3 | 9 |",
            "<!-- end generated -->",
        ]
    )
    # Without the document its file is embedded nowhere.
    assert figures.check(readme, tmp_path) == [
        "docs/generated/u.md is not embedded in README.md (add its markers)"
    ]
    problems = figures.check(readme, tmp_path, {"docs/doc.md": doc})
    assert len(problems) == 1, problems
    assert problems[0].startswith(
        "docs/doc.md line 2: table docs/generated/u.md, row 4"
    )
    assert "docs/doc.md: | 3 | 9 |" in problems[0]
    fixed = figures.embed(doc, tmp_path, "docs/doc.md")
    assert figures.check(readme, tmp_path, {"docs/doc.md": fixed}) == []


def test_a_reports_body_drops_the_title_only(tmp_path):
    md = tmp_path / "summary.md"
    md.write_text("# Robustness\n\nSeed 1, 2 draws.\n\n| a |\n|---|\n")
    assert figures.summary_body(md) == ["Seed 1, 2 draws.", "", "| a |", "|---|"]


def test_a_run_the_machine_stalled_is_named_disturbed(tmp_path):
    quiet = {
        "link_gaps": 0,
        "link_losses": 0,
        "ridden_through_ticks": 0,
        "safe_stops": 1,
    }
    log = tmp_path / "trial.log"
    log.write_text('sim_host: ...\n{"mode": "lockstep", "holds": 0, "steps": 10}\n')
    # A safe stop of the controller's own (the ground adaptation's) is part of the walk.
    assert figures.disturbed(quiet, log) is None
    assert "link_gaps 1" in figures.disturbed(
        {**quiet, "link_gaps": 1, "link_losses": 1}
    )
    log.write_text('{"mode": "lockstep", "holds": 2}\n')
    assert (
        figures.disturbed(quiet, log)
        == "sim host holds 2: the machine stalled a process"
    )


def test_a_results_file_replaced_without_make_reports_is_stale(tmp_path, monkeypatch):
    data = tmp_path / "docs" / "data" / "r" / "trials.csv"
    data.parent.mkdir(parents=True)
    data.write_text("trial,draw\na,00000\n")
    monkeypatch.setattr(figures, "ROOT", tmp_path)
    monkeypatch.setattr(figures, "GENERATED", tmp_path / "docs" / "generated")
    figures.write_generated("r.md", "dmpwalk r --report", TABLE, data)
    first = (tmp_path / "docs" / "generated" / "r.md").read_text().splitlines()[0]
    assert f"data docs/data/r/trials.csv sha256:{figures.data_digest(data)}" in first
    assert figures.stale_data(tmp_path) == []
    data.write_text("trial,draw\na,00000\nb,00001\n")
    (problem,) = figures.stale_data(tmp_path)
    assert problem.startswith("docs/generated/r.md: docs/data/r/trials.csv is ")
    assert problem.endswith("run `make reports`")
    # A directory of results (the feedback gains' pairs): a file added to it is a change.
    pairs = tmp_path / "docs" / "data" / "g"
    (pairs / "a--b").mkdir(parents=True)
    (pairs / "a--b" / "trials.csv").write_text("x\n")
    before = figures.data_digest(pairs)
    (pairs / "c--d").mkdir()
    (pairs / "c--d" / "trials.csv").write_text("x\n")
    assert figures.data_digest(pairs) != before
