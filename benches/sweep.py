"""Trial-runner benchmark (issue 17.6): trials per minute with ``--jobs 1`` and ``--jobs 2`` for
the same trials, and each executor's overhead per trial.

``python benches/sweep.py --bin target/release/dmpwalk --trials 20 --out DIR``

The trials are the tiny robustness protocol's (``configs/robustness_tiny.toml``: level changes
and friction, feedback off and on), ``--trials`` of them in all (a multiple of 4). Per run: the
sweep's wall time, trials per minute, and per trial the overhead = the trial's wall time (the
``dmpwalk trial`` process: start-up, sim host start, IPC set-up, run, measurement) minus the
controller loop's own wall time (``summary.json``). The digests of the two runs must be equal.
Writes ``DIR/sweep.json`` and prints it. It loads both cores: run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run(binary: Path, out: Path, draws: int, jobs: int) -> dict:
    if out.exists():
        shutil.rmtree(out)
    cmd = [
        str(binary), "robustness", "--config", str(ROOT / "configs/robustness_tiny.toml"),
        "--out", str(out), "--trials", str(draws), "--jobs", str(jobs),
    ]  # fmt: skip
    start = time.monotonic()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.monotonic() - start
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    overheads = []
    for r in rows:
        summary = json.loads((Path(r["dir"]) / "summary.json").read_text())
        overheads.append(float(r["wall_time_s"]) - float(summary["wall_time"]))
    return {
        "jobs": jobs,
        "trials": len(rows),
        "wall_s": wall,
        "trials_per_minute": 60.0 * len(rows) / wall,
        "trial_wall_median_s": statistics.median(float(r["wall_time_s"]) for r in rows),
        "overhead_median_s": statistics.median(overheads),
        "overhead_max_s": max(overheads),
        "digests": {r["name"]: r["digest"] for r in rows},
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bin", type=Path, required=True)
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    if a.trials < 4 or a.trials % 4:
        raise SystemExit("--trials must be a positive multiple of 4 (2 categories x off/on)")
    a.out.mkdir(parents=True, exist_ok=True)
    runs = [run(a.bin, a.out / f"jobs{j}", a.trials // 4, j) for j in (1, 2)]
    same = runs[0]["digests"] == runs[1]["digests"]
    result = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "command": " ".join(sys.argv),
        "runs": [{k: v for k, v in r.items() if k != "digests"} for r in runs],
        "speedup_jobs2": runs[0]["wall_s"] / runs[1]["wall_s"],
        "digests_equal": same,
    }
    (a.out / "sweep.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
