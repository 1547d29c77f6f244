"""``robustness.png`` for ``dmpwalk robustness``: success against the size of the disturbance.

``python -m sim_host.figures.robustness --table figure.csv --out robustness.png``

The table (written by ``dmpwalk robustness`` from its results file) has one row per category,
setting (feedback ``off`` / ``on``) and bin of the disturbance's size: ``category, axis, setting,
bin_lo, bin_hi, n, k, rate, ci_lo, ci_hi`` (rate = k / n, the interval a 95 % Wilson interval).
One panel per category; each setting a line through the bins' centres with the interval as
error bars. Empty bins are left out.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLUMNS = ("category", "axis", "setting", "bin_lo", "bin_hi", "n", "k", "rate", "ci_lo", "ci_hi")
STYLE = {"off": ("tab:red", "o", "feedback off"), "on": ("tab:blue", "s", "feedback on")}


def read_table(path: Path) -> list[dict[str, str]]:
    """The table's rows; a missing column is an error naming the file."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise SystemExit(f"{path}: missing columns {', '.join(missing)}")
        return list(reader)


def draw(rows: list[dict[str, str]], out: Path) -> None:
    """One panel per category, success rate against the bin centre, off and on."""
    categories = list(dict.fromkeys(r["category"] for r in rows))
    if not categories:
        raise SystemExit("the table has no rows")
    fig, axes = plt.subplots(
        1, len(categories), figsize=(4.2 * len(categories), 3.4), squeeze=False
    )
    for ax, cat in zip(axes[0], categories, strict=True):
        mine = [r for r in rows if r["category"] == cat]
        for setting, (colour, marker, label) in STYLE.items():
            pts = [r for r in mine if r["setting"] == setting and int(r["n"]) > 0]
            if not pts:
                continue
            x = [0.5 * (float(r["bin_lo"]) + float(r["bin_hi"])) for r in pts]
            y = [100.0 * float(r["rate"]) for r in pts]
            # The interval's ends come rounded (k = 0 gives a lower end of ~1e-17, not 0):
            # a bar is never negative.
            lo = [100.0 * max(0.0, float(r["rate"]) - float(r["ci_lo"])) for r in pts]
            hi = [100.0 * max(0.0, float(r["ci_hi"]) - float(r["rate"])) for r in pts]
            n = sum(int(r["n"]) for r in pts)
            ax.errorbar(
                x, y, yerr=[lo, hi], color=colour, marker=marker, capsize=3,
                label=f"{label} (n = {n})",
            )  # fmt: skip
        ax.set_title(cat)
        ax.set_xlabel(mine[0]["axis"])
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    axes[0][0].set_ylabel("success (%), 95 % Wilson interval")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--table", type=Path, required=True, help="figure.csv")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = parser.parse_args(argv)
    rows = read_table(args.table)
    for r in rows:
        if not math.isfinite(float(r["bin_lo"])) or not math.isfinite(float(r["bin_hi"])):
            raise SystemExit(f"{args.table}: a bin edge is not finite: {r}")
    draw(rows, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
