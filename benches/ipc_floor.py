"""Collates runs of the ``ipc`` bench of two code versions into ``benches/ipc_floor.json``.

The loop's IPC before and after a change (issue 13.4: the command loaned before the wait and
filled in place, the sensor sample read in place) cannot both come from one checkout, so each
version's bench executable is run in turn, alternating, a few times, and each run's
``ipc_round_trip.json`` is kept; this script takes the median round trip of each run and writes
them side by side for ``benches/report.py`` (section 2a of BENCHMARKS.md).

Usage::

    .venv/bin/python benches/ipc_floor.py --before RUN.json ... --after RUN.json ... \\
        --before-code "main at b316dcf" --after-code "branch loop" --command "..."
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

#: The round trips compared (the controller's ports and the two floors).
KEYS = [
    "iceoryx2_rust_rust",
    "iceoryx2_rust_rust_loan_echo",
    "iceoryx2_floor_send_copy",
    "iceoryx2_floor_loan",
]


def side(paths: list[str], code: str) -> dict:
    p50: dict[str, list[float]] = {k: [] for k in KEYS}
    load = []
    for path in paths:
        doc = json.loads(Path(path).read_text())
        for k in KEYS:
            r = doc["round_trip"].get(k)
            if r is not None:
                p50[k].append(r["p50_ns"])
        one_min = [str(doc.get(k, "?")).split(" ")[0] for k in ("loadavg_before", "loadavg_after")]
        load.append(" → ".join(one_min))
    missing = [k for k, v in p50.items() if len(v) != len(paths)]
    if missing:
        sys.exit(f"ipc_floor: {', '.join(missing)} missing from some of {', '.join(paths)}")
    return {"code": code, "p50_ns": p50, "loadavg": load}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--before", nargs="+", required=True, help="runs of the old code")
    p.add_argument("--after", nargs="+", required=True, help="runs of the new code")
    p.add_argument("--before-code", required=True, help="what the old code is")
    p.add_argument("--after-code", required=True, help="what the new code is")
    p.add_argument("--command", required=True, help="how each run was made")
    p.add_argument(
        "--repeated",
        type=int,
        default=0,
        help="bench invocations repeated because the machine stalled one past the 2 s reply bound",
    )
    p.add_argument("--out", default=str(Path(__file__).with_name("ipc_floor.json")))
    args = p.parse_args()
    before = side(args.before, args.before_code)
    after = side(args.after, args.after_code)
    loads = before["loadavg"] + after["loadavg"]
    doc = {
        "measured": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "command": args.command,
        "method": (
            f"{len(args.before)} runs of each version, alternating; each figure is the median of "
            "up to 20,000 individually timed round trips of one run (CommandSample out, "
            "SensorSample back, both processes busy-polling, pinned to the two cores), and the "
            "table's before and after are the medians of the runs."
        ),
        "machine": (
            "The machine was shared while these ran (other sessions building and testing on its "
            "two cores; 1-minute load average at the start → end of each run: "
            + "; ".join(loads)
            + "), so the tails and criterion's batch means are the machine's stalls; the "
            "medians are the figures to compare."
            + (
                f" {args.repeated} bench invocation(s) that a stall held past the bench's 2 s "
                "reply bound were run again."
                if args.repeated
                else ""
            )
        ),
        "before": before,
        "after": after,
    }
    Path(args.out).write_text(json.dumps(doc, indent=2, ensure_ascii=False) + "\n")
    print(f"ipc_floor: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
