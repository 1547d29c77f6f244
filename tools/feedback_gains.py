"""How the balance feedback's committed gains are chosen (issue 15.2; docs/feedback_gains.md).

``.venv/bin/python tools/feedback_gains.py --out out/feedback-gains [--trials N] [--jobs J]``

Every candidate in ``configs/feedback_gains/`` (a ``[feedback]`` section each) is walked on the
training draws of ``configs/robustness_train.toml``: the protocol's distributions
(``configs/robustness.toml``) with another seed, so no evaluation draw is ever seen while
choosing. The candidates run in pairs through ``dmpwalk robustness`` (its ``off`` and ``on``
columns are then two candidates on the same draws, which halves the runs against walking each
beside open loop). The controller of a candidate is ``configs/walk_feedback.toml`` with its
``[feedback]`` section replaced; nothing else changes.

The choice: the candidate with the most successful trials over all categories (a tie goes to
the one with fewer terms on), unless the committed candidate (the one whose ``[feedback]`` is
``configs/walk_feedback.toml``'s) is within the noise of it: all candidates walk the same
draws, so the two are compared draw by draw, and the committed one is replaced only when the
best walks significantly more of the draws on which they differ (two-sided sign test,
p < ``SIGNIFICANCE``). Writes ``DIR/PAIR/`` (the robustness outputs, PAIR =
``OFF--ON``) and ``DIR/choice.md`` (successes per candidate and category, the choice), and
prints the latter.

``tools/feedback_gains.py --report DATA --out DIR`` runs nothing: ``DIR/choice.md`` from the
``DATA/PAIR/trials.csv`` files of an earlier run alone (``make reports`` does this with the
committed ``docs/data/feedback-gains/`` for ``docs/feedback_gains.md``).
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import subprocess
import sys
import tomllib
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
#: Generated configs live beside the committed ones (relative paths hold); git ignores them.
TEMP_PREFIX = ".tune-gains-"
#: A candidate replaces the committed one only with a sign test below this (two-sided).
SIGNIFICANCE = 0.05

#: candidate -> (category, draw) -> crossed.
Outcomes = dict[str, dict[tuple[str, str], bool]]


def feedback_section(text: str) -> str:
    """The ``[feedback.*]`` tables of a controller config or candidate file."""
    start = text.index("[feedback.")
    end = text.find("\n[[script]]", start)
    end = text.find("\n# A scripted operator", start) if end < 0 else end
    return text[start : end if end >= 0 else len(text)].rstrip("\n") + "\n"


def controller_text(candidate: Path) -> str:
    base = (CONFIGS / "walk_feedback.toml").read_text()
    old = feedback_section(base)
    return base.replace(old, feedback_section(candidate.read_text()), 1)


def terms_on(candidate: Path) -> int:
    return len(
        re.findall(
            r"^enabled = true", feedback_section(candidate.read_text()), re.MULTILINE
        )
    )


def protocol_text(off: str, on: str) -> str:
    text = (CONFIGS / "robustness_train.toml").read_text()
    text, n = re.subn(
        r'^off = "[^"]*"', f'off = "{off}"', text, count=1, flags=re.MULTILINE
    )
    text, m = re.subn(
        r'^on = "[^"]*"', f'on = "{on}"', text, count=1, flags=re.MULTILINE
    )
    if n != 1 or m != 1:
        raise SystemExit(
            "configs/robustness_train.toml: no `off = ...` / `on = ...` lines"
        )
    return text


def successes(trials_csv: Path) -> dict[tuple[str, str], list[int]]:
    """(setting, category) -> [successes, trials]."""
    out: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
    with open(trials_csv, newline="") as f:
        for row in csv.DictReader(f):
            cell = out[(row["feedback"], row["category"])]
            cell[0] += row["crossed"] == "true"
            cell[1] += 1
    return out


def draw_outcomes(trials_csv: Path) -> dict[str, dict[tuple[str, str], bool]]:
    """setting -> (category, draw) -> crossed."""
    out: dict[str, dict[tuple[str, str], bool]] = defaultdict(dict)
    with open(trials_csv, newline="") as f:
        for row in csv.DictReader(f):
            out[row["feedback"]][(row["category"], row["draw"])] = (
                row["crossed"] == "true"
            )
    return out


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign test: the chance of a split at least this uneven among
    ``wins + losses`` draws if either side were as likely to win each."""
    n = wins + losses
    if n == 0:
        return 1.0
    k = min(wins, losses)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n)


def committed_candidate(candidates: list[Path]) -> str | None:
    """The candidate whose ``[feedback]`` is ``configs/walk_feedback.toml``'s, if any."""
    committed = tomllib.loads((CONFIGS / "walk_feedback.toml").read_text()).get(
        "feedback"
    )
    for c in candidates:
        if tomllib.loads(c.read_text()).get("feedback") == committed:
            return c.stem
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument(
        "--trials", type=int, help="draws per category (default: the config's)"
    )
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--bin", type=Path, default=ROOT / "target/release/dmpwalk")
    ap.add_argument("--resume", action="store_true", help="finish interrupted runs")
    ap.add_argument(
        "--report",
        type=Path,
        metavar="DATA",
        help="run nothing: OUT/choice.md from DATA/OFF--ON/trials.csv of an earlier run",
    )
    a = ap.parse_args()
    candidates = sorted((CONFIGS / "feedback_gains").glob("*.toml"))
    if a.report is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        table, outcomes = pair_table(a.report)
        text = choice(table, outcomes, candidates)
        (a.out / "choice.md").write_text(text)
        print(text)
        return 0
    if len(candidates) < 2:
        raise SystemExit("configs/feedback_gains/: fewer than two candidates")
    a.out.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict[str, list[int]]] = {}
    outcomes: Outcomes = {}
    written: list[Path] = []
    try:
        for c in candidates:
            p = CONFIGS / f"{TEMP_PREFIX}{c.stem}.toml"
            p.write_text(controller_text(c))
            written.append(p)
        pairs = [candidates[i : i + 2] for i in range(0, len(candidates), 2)]
        if len(pairs[-1]) == 1:
            pairs[-1] = [candidates[0], pairs[-1][0]]
        for off, on in pairs:
            name = f"{off.stem}--{on.stem}"
            proto = CONFIGS / f"{TEMP_PREFIX}{name}.toml"
            proto.write_text(
                protocol_text(
                    f"{TEMP_PREFIX}{off.stem}.toml", f"{TEMP_PREFIX}{on.stem}.toml"
                )
            )
            written.append(proto)
            cmd = [
                str(a.bin),
                "robustness",
                "--config",
                str(proto),
                "--out",
                str(a.out / name),
            ]
            cmd += ["--jobs", str(a.jobs), "--service-prefix", f"gains-{name}"]
            if a.resume:
                cmd.append("--resume")
            if a.trials:
                cmd += ["--trials", str(a.trials)]
            print("+", " ".join(cmd), flush=True)
            subprocess.run(cmd, check=True)
            trials = a.out / name / "trials.csv"
            record(table, outcomes, trials, off.stem, on.stem)
    finally:
        for p in written:
            p.unlink(missing_ok=True)
    text = choice(table, outcomes, candidates)
    (a.out / "choice.md").write_text(text)
    print(text)
    return 0


def pair_table(data: Path) -> tuple[dict[str, dict[str, list[int]]], Outcomes]:
    """candidate -> category -> [successes, trials], and each candidate's outcome per draw,
    from the ``DATA/OFF--ON/trials.csv`` files of a run."""
    table: dict[str, dict[str, list[int]]] = {}
    outcomes: Outcomes = {}
    pairs = sorted(p for p in data.iterdir() if p.is_dir() and "--" in p.name)
    if not pairs:
        raise SystemExit(
            f"{data}: no OFF--ON/trials.csv (a tools/feedback_gains.py run)"
        )
    for pair in pairs:
        off, on = pair.name.split("--", 1)
        trials = pair / "trials.csv"
        if not trials.exists():
            raise SystemExit(f"{pair}: no trials.csv")
        record(table, outcomes, trials, off, on)
    return table, outcomes


def record(
    table: dict[str, dict[str, list[int]]],
    outcomes: Outcomes,
    trials_csv: Path,
    off: str,
    on: str,
) -> None:
    """A pair's successes into ``table`` and its per-draw outcomes into ``outcomes``: its
    ``off`` column is candidate ``off``'s, ``on`` candidate ``on``'s."""
    got = successes(trials_csv)
    per_draw = draw_outcomes(trials_csv)
    for setting, cand in (("off", off), ("on", on)):
        table.setdefault(cand, {})
        for (s, cat), cell in got.items():
            if s == setting:
                table[cand][cat] = cell
        outcomes.setdefault(cand, {}).update(per_draw.get(setting, {}))


def choice(
    table: dict[str, dict[str, list[int]]],
    outcomes: Outcomes,
    candidates: list[Path],
    committed: str | None = None,
) -> str:
    """``choice.md``: successes per candidate and category, and the choice. ``committed``
    defaults to :func:`committed_candidate`."""
    if committed is None:
        committed = committed_candidate(candidates)
    terms = {c.stem: terms_on(c) for c in candidates}
    unknown = sorted(set(table) - set(terms))
    if unknown:
        raise SystemExit(
            f"candidates {', '.join(unknown)} ran but are not in configs/feedback_gains/"
        )
    cats = sorted({c for row in table.values() for c in row})
    total = {k: sum(v[0] for v in row.values()) for k, row in table.items()}
    best = max(table, key=lambda k: (total[k], -terms[k]))
    chosen, why = best, "most successes; a tie goes to fewer terms"
    if committed in table and committed != best:
        shared = outcomes[best].keys() & outcomes[committed].keys()
        wins = sum(outcomes[best][d] and not outcomes[committed][d] for d in shared)
        losses = sum(outcomes[committed][d] and not outcomes[best][d] for d in shared)
        p = sign_test(wins, losses)
        if p >= SIGNIFICANCE:
            chosen = committed
            why = (
                f"the committed candidate, within the noise of the most successful, "
                f"`{best}`: of the draws on which they differ `{best}` walks {wins}, "
                f"`{committed}` {losses}, sign test p = {p:.2f} >= {SIGNIFICANCE}"
            )
        else:
            why = (
                f"most successes, and significantly more than the committed `{committed}`: "
                f"of the draws on which they differ {wins} against {losses}, sign test "
                f"p = {p:.3f} < {SIGNIFICANCE}"
            )
    lines = [
        "# Feedback gain candidates on the training draws (configs/robustness_train.toml)",
        "",
        "| candidate | terms on | " + " | ".join(cats) + " | total |",
        "|---|---|" + "---|" * len(cats) + "---|",
    ]
    for k in sorted(table, key=lambda k: (-total[k], terms[k])):
        cells = [
            f"{table[k][c][0]}/{table[k][c][1]}" if c in table[k] else "-" for c in cats
        ]
        n = sum(v[1] for v in table[k].values())
        lines.append(
            f"| {k} | {terms[k]} | " + " | ".join(cells) + f" | {total[k]}/{n} |"
        )
    lines += ["", f"Chosen: `{chosen}` ({why})."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
