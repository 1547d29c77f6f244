"""tools/feedback_gains.py: the choice among gain candidates, and when it replaces the
committed one."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import feedback_gains as fg


def candidates(tmp_path: Path) -> list[Path]:
    """Two candidates, one term on each."""
    out = []
    for name in ("a", "b"):
        p = tmp_path / f"{name}.toml"
        p.write_text("[feedback.ground]\nenabled = true\n")
        out.append(p)
    return out


def walked(crossed_a: list[bool], crossed_b: list[bool]):
    """The table and per-draw outcomes of two candidates on the same stairs draws."""
    outcomes = {
        k: {("stairs", f"{i:05}"): c for i, c in enumerate(v)}
        for k, v in (("a", crossed_a), ("b", crossed_b))
    }
    table = {k: {"stairs": [sum(v.values()), len(v)]} for k, v in outcomes.items()}
    return table, outcomes


def chosen(text: str) -> str:
    return text.split("Chosen: `")[1].split("`")[0]


def test_the_sign_test_is_the_exact_binomial_one():
    assert fg.sign_test(0, 0) == 1.0
    assert fg.sign_test(1, 0) == 1.0
    # 7 of 7 one way: 2 / 128.
    assert abs(fg.sign_test(7, 0) - 2 / 128) < 1e-12
    assert fg.sign_test(3, 17) == fg.sign_test(17, 3)
    assert fg.sign_test(19, 7) < 0.05 < fg.sign_test(18, 11)


def test_the_committed_candidate_is_kept_within_the_noise(tmp_path):
    cands = candidates(tmp_path)
    # b walks two draws more: 3 against 1 where they differ.
    a = [True] * 6 + [True, False, False, False]
    b = [True] * 6 + [False, True, True, True]
    table, outcomes = walked(a, b)
    text = fg.choice(table, outcomes, cands, committed="a")
    assert chosen(text) == "a"
    assert "p = 0.62" in text
    # Without a committed candidate among them, the most successful one.
    assert chosen(fg.choice(table, outcomes, cands, committed="other")) == "b"


def test_a_candidate_significantly_better_replaces_the_committed_one(tmp_path):
    cands = candidates(tmp_path)
    a = [False] * 10 + [True] * 2
    b = [True] * 10 + [True] * 2
    table, outcomes = walked(a, b)
    text = fg.choice(table, outcomes, cands, committed="a")
    assert chosen(text) == "b"
    assert "significantly more than the committed `a`" in text
