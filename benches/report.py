"""Regenerates BENCHMARKS.md at the repository root from the benchmark outputs.

Inputs (whatever of them exists; a missing one leaves its section saying how to produce it):

- criterion's estimates, ``target/criterion/**/new/{benchmark,estimates}.json`` (``make bench``);
- the IPC tail figures, ``target/bench-results/ipc_round_trip.json`` (the ``ipc`` bench);
- the HIL figures, ``target/bench-results/hil.json`` (``make bench-hil``, ``benches/hil.py``);
- the loop's IPC before and after loaning ahead and reading in place (issue 13.4),
  ``benches/ipc_floor.json`` (committed: the "before" is another commit's code; written by
  ``benches/ipc_floor.py``).

Medians throughout; ratios beside absolute times, since absolute times move from machine to
machine. Each target is checked and, where it is missed, the report says so and what the
figures say about why.

Usage: ``.venv/bin/python benches/report.py [--out BENCHMARKS.md]``
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
TARGET = ROOT / "target"
CRITERION = TARGET / "criterion"
RESULTS = TARGET / "bench-results"
PERIOD_NS = 1e6  # the 1 kHz control period

# Targets of issue 9 (medians on this machine).
TICK_TARGET_NS = 5000.0
SIX_DMP_TARGET_NS = 1000.0
IK_TARGET_NS = 300.0
#: Issue 18: one leg's IK on an imported robot's general chain (closed form + damped Newton).
CHAIN_IK_TARGET_NS = 2000.0
#: Issue 15: the whole tick with all four balance feedback terms on.
FEEDBACK_TICK_TARGET_NS = 2000.0
ONE_WAY_TARGET_NS = 1000.0
IOX_VS_UDS_TARGET = 0.5
LOOP_VS_ALONE_TARGET = 0.7
LOOP_RTF_TARGET = 5.0
#: Realtime targets against the machine's own floor, cyclictest with the same period, policy and
#: duration in the same `make bench-hil` (issue 16): the loop's missed ticks at most 1.5x
#: cyclictest's share of wake-ups late by at least one period; its lateness p99 at most 1.2x
#: cyclictest's.
MISSED_VS_FLOOR_TARGET = 1.5
P99_VS_FLOOR_TARGET = 1.2


# --------------------------------------------------------------------------------------------
# Formatting


def fmt_ns(ns: float | None) -> str:
    """A duration in the unit that reads best."""
    if ns is None:
        return "n/a"
    if ns < 1e3:
        return f"{ns:.0f} ns"
    if ns < 1e6:
        return f"{ns / 1e3:.2f} µs" if ns < 1e4 else f"{ns / 1e3:.1f} µs"
    return f"{ns / 1e6:.2f} ms"


def fmt_x(x: float | None, digits: int = 2) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}×"


def table(header: list[str], rows: list[list[str]], text_last: bool = False) -> list[str]:
    """A Markdown table: the first column (and the last, if ``text_last``) left-aligned."""
    align = ["---"] + ["---:"] * (len(header) - 1)
    if text_last:
        align[-1] = "---"
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join(align) + " |"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def stamp(path: Path) -> str:
    return time.strftime("%Y-%m-%d %H:%M", time.localtime(path.stat().st_mtime))


# --------------------------------------------------------------------------------------------
# Inputs


@dataclass
class Estimate:
    median_ns: float
    mean_ns: float
    measured: str
    path: Path


def criterion_estimates() -> dict[str, Estimate]:
    """Criterion's estimates by full id (``group/function`` or ``name``)."""
    found: dict[str, Estimate] = {}
    if not CRITERION.is_dir():
        return found
    for meta in CRITERION.glob("**/new/benchmark.json"):
        est_path = meta.with_name("estimates.json")
        if not est_path.exists():
            continue
        try:
            full_id = json.loads(meta.read_text())["full_id"]
            est = json.loads(est_path.read_text())
        except (OSError, KeyError, json.JSONDecodeError):
            continue
        found[full_id] = Estimate(
            median_ns=est["median"]["point_estimate"],
            mean_ns=est["mean"]["point_estimate"],
            measured=stamp(est_path),
            path=est_path,
        )
    return found


def read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def first_line(cmd: list[str]) -> str:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=30, check=False)
        return out.stdout.strip().splitlines()[0] if out.stdout.strip() else "n/a"
    except (OSError, subprocess.SubprocessError):
        return "n/a"


def machine() -> list[str]:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    nproc = first_line(["nproc"])
    versions = []
    for pkg in ("mujoco", "iceoryx2", "numpy"):
        try:
            versions.append(f"{pkg} {importlib.metadata.version(pkg)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{pkg} not installed")
    rows = [
        ["CPU (`/proc/cpuinfo` model name)", model],
        ["cores (`nproc`)", nproc],
        ["kernel", f"{platform.system()} {platform.release()} ({platform.machine()})"],
        ["rustc", first_line(["rustc", "--version"])],
        ["Python", f"{platform.python_version()}; " + ", ".join(versions)],
        ["iceoryx2 (Rust crate)", "0.10.0 (pinned in Cargo.toml)"],
    ]
    return ["| | |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows]


# --------------------------------------------------------------------------------------------
# Sections


@dataclass
class Verdict:
    what: str
    goal: str
    measured: str
    met: bool | None  # None: not measured
    why: str = ""


def verdict_text(v: Verdict) -> str:
    if v.met is None:
        return "not measured"
    return "met" if v.met else "**missed**"


def compute_section(est: dict[str, Estimate], verdicts: list[Verdict]) -> list[str]:
    rows_spec = [
        ("dmp_step", "one DMP step (transformation system)", None),
        ("basis_evaluate", "basis activations ψ_i (N = 50)", None),
        ("dmp_tick_single", "one DMP with its oscillator", None),
        ("biped_tick_six_dmps", "six-DMP step of a biped tick", SIX_DMP_TARGET_NS),
        ("biped_tick_six_dmps_omega_ramp", "six-DMP step, ω changing every tick", None),
        ("ik/one_leg", "one leg's IK", IK_TARGET_NS),
        (
            "ik/one_leg_general_chain",
            "one leg's IK on an imported robot's general chain (issue 18)",
            CHAIN_IK_TARGET_NS,
        ),
        ("ik/both_legs", "both legs' IK into the wire's joint array", None),
        ("ik/fk_one_leg", "one leg's FK", None),
        ("ik/joint_velocities_one_leg", "one leg's joint velocities (qd_des)", None),
        ("tick/controller", "`Controller::tick`, walking", None),
        ("tick/full", "whole tick: tick + guard + telemetry record", TICK_TARGET_NS),
        (
            "tick/full_feedback",
            "whole tick with all four feedback terms on",
            FEEDBACK_TICK_TARGET_NS,
        ),
        ("tick/clock_pair", "(timer cost inside the tick figures)", None),
    ]
    lines = ["## 1. Compute: DMPs, leg IK, the whole control tick", ""]
    present = [r for r in rows_spec if r[0] in est]
    if not present:
        return lines + ["Not measured yet: run `make bench`.", ""]
    dates = sorted({est[r[0]].measured for r in present})
    lines += [
        "Command: `cargo bench -p dmpwalk-benches --bench dmp --bench ik --bench tick` (part of "
        f"`make bench`); measured {dates[0]}"
        + (f" to {dates[-1]}" if dates[-1] != dates[0] else "")
        + ". Criterion medians of 100 samples; share of the 1 ms control period beside each.",
        "",
    ]
    rows = []
    for key, what, target in present:
        m = est[key].median_ns
        tgt = "" if target is None else f"≤ {fmt_ns(target)}"
        status = ""
        if target is not None:
            met = m <= target
            status = f"{'met' if met else '**missed**'} ({target / m:.1f}× headroom)"
            if not met:
                status = f"**missed** ({m / target:.1f}× over)"
        rows.append([f"`{key}`: {what}", fmt_ns(m), f"{m / PERIOD_NS * 100:.3f}%", tgt, status])
    lines += table(["benchmark", "median", "of period", "target", ""], rows, text_last=True)
    lines += [
        "",
        "The tick benchmarks run the walking controller of `configs/walk.toml` after stand-up "
        "and start, fed by a kinematic stand-in robot on level ground (perfect servo, contacts "
        "from the soles' height) whose update is not timed; each tick is timed on its own, so "
        "the tick figures include one clock read pair (`tick/clock_pair`). `tick/full_feedback` "
        "is `tick/full` with `configs/walk_feedback.toml`'s four feedback terms all switched on "
        "(the costliest tick); `ik/one_leg_general_chain` solves on `robots/mini`'s imported "
        "chain.",
        "",
    ]
    if "tick/full" in est and "tick/full_feedback" in est:
        full, fb = est["tick/full"].median_ns, est["tick/full_feedback"].median_ns
        lines += [
            f"With every feedback term on the tick takes {fb / full:.2f}× the open-loop one "
            f"({fmt_ns(fb)} against {fmt_ns(full)}, the same run).",
            "",
        ]
    for key, what, target in rows_spec:
        if target is None:
            continue
        m = est[key].median_ns if key in est else None
        verdicts.append(
            Verdict(
                what=what,
                goal=f"≤ {fmt_ns(target)}",
                measured=fmt_ns(m),
                met=None if m is None else m <= target,
                why=""
                if m is None or m <= target
                else "the median is above the target on this machine; see the table.",
            )
        )
    return lines


IPC_ROWS = [
    ("iceoryx2_rust_rust", "iceoryx2, Rust ↔ Rust (controller's ports ↔ Rust echo)"),
    (
        "iceoryx2_rust_rust_loan_echo",
        "iceoryx2, Rust ↔ Rust (controller's ports ↔ Rust echo loaning ahead)",
    ),
    ("iceoryx2_floor_send_copy", "floor: minimal iceoryx2 ping-pong, `send_copy` both sides"),
    ("iceoryx2_floor_loan", "floor: minimal iceoryx2 ping-pong, both loaning before the wait"),
    ("iceoryx2_rust_python", "iceoryx2, Rust ↔ Python (`sim_host --echo`)"),
    ("uds_rust_rust", "Unix domain socket (datagram), Rust ↔ Rust"),
    ("udp_rust_rust", "UDP on loopback, Rust ↔ Rust"),
    ("core_to_core_atomic", "floor: one cache line between the two cores (threads)"),
]


#: The controller's ports beside the minimal ping-pong with the same kind of peer.
PORTS_VS_FLOOR = [
    ("iceoryx2_rust_rust", "iceoryx2_floor_send_copy", "an echo that copies (`send_copy`)"),
    ("iceoryx2_rust_rust_loan_echo", "iceoryx2_floor_loan", "an echo that loans ahead"),
]


def ports_vs_floor(rtt: dict[str, float]) -> list[str]:
    """One sentence per pair of the controller's ports and the floor of the same peer."""
    parts = [
        f"against {peer} the controller's ports take {fmt_ns(rtt[ours])}, "
        f"{rtt[ours] / rtt[floor]:.2f}× the minimal ping-pong's {fmt_ns(rtt[floor])}"
        for ours, floor, peer in PORTS_VS_FLOOR
        if ours in rtt and floor in rtt
    ]
    if not parts:
        return []
    return [
        "The controller's ports at the floor (the same payloads and service settings, the "
        "ports used as the loop uses them: the next command loaned before the wait, the reply "
        "read in place): " + "; ".join(parts) + ".",
        "",
    ]


def median(values: list[float]) -> float:
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def ipc_floor_section(doc: dict[str, Any] | None) -> list[str]:
    """The loop's IPC before and after issue 13.4, from ``benches/ipc_floor.json``."""
    if not doc:
        return []
    before, after = doc["before"], doc["after"]
    lines = [
        "### 2a. The loop's IPC at the floor, before and after (issue 13.4)",
        "",
        f"Command: {doc['command']}; measured {doc['measured']}. Before: {before['code']}. "
        f"After: {after['code']}. {doc['method']}",
        "",
    ]
    med = {
        side: {k: median(v) for k, v in d["p50_ns"].items()}
        for side, d in doc.items()
        if side in ("before", "after")
    }
    rows = []
    for key, what in IPC_ROWS:
        if key not in med["before"] and key not in med["after"]:
            continue
        b, a = med["before"].get(key), med["after"].get(key)
        rows.append(
            [
                what,
                fmt_ns(b),
                fmt_ns(a),
                fmt_x(a / b) if a and b else "n/a",
                ", ".join(fmt_ns(x) for x in before["p50_ns"].get(key, [])),
                ", ".join(fmt_ns(x) for x in after["p50_ns"].get(key, [])),
            ]
        )
    lines += table(
        ["round trip", "before", "after", "after / before", "before, each run", "after, each run"],
        rows,
    )
    lines += ["", "Ratio to the floor (medians of the runs):", ""]
    rows = []
    for ours, floor, peer in PORTS_VS_FLOOR:
        row = [f"controller's ports ÷ floor, against {peer}"]
        for side in ("before", "after"):
            m = med[side]
            row.append(fmt_x(m[ours] / m[floor]) if ours in m and floor in m else "n/a")
        rows.append(row)
    lines += table(["", "before", "after"], rows)
    lines += [
        "",
        "Against the echo that copies, the ports now come in under that floor: they loan their "
        "next command while they wait and the `send_copy` floor does not; the like-for-like "
        "floor is the one whose both sides loan ahead, as iceoryx2's own benchmark does.",
        "",
        doc["machine"],
        "",
    ]
    return lines


def ipc_section(est: dict[str, Estimate], verdicts: list[Verdict]) -> list[str]:
    lines = ["## 2. IPC: the loop's payload round trip, iceoryx2 beside sockets", ""]
    tails = read_json(RESULTS / "ipc_round_trip.json") or {}
    timed = tails.get("round_trip", {})
    crit = {
        k: est[f"ipc_round_trip/{k}"].median_ns for k, _ in IPC_ROWS if f"ipc_round_trip/{k}" in est
    }
    # The median round trip: of the round trips timed one by one where there are, else
    # criterion's (a median of batch means, which also carries the batches' outliers).
    rtt = {
        k: timed[k]["p50_ns"] if k in timed else crit[k]
        for k, _ in IPC_ROWS
        if k in timed or k in crit
    }
    if not rtt:
        verdicts.append(Verdict("Rust ↔ Rust one-way", "≤ 1 µs", "n/a", None))
        verdicts.append(Verdict("iceoryx2 vs Unix socket round trip", "≤ 0.5×", "n/a", None))
        return lines + ["Not measured yet: run `make bench`.", ""]
    src = RESULTS / "ipc_round_trip.json"
    measured = stamp(src) if src.exists() else est[f"ipc_round_trip/{next(iter(crit))}"].measured
    cmd_b = tails.get("command_bytes", "?")
    sen_b = tails.get("sensor_bytes", "?")
    pinned = tails.get("pinned")
    lines += [
        "Command: `cargo bench -p dmpwalk-benches --bench ipc` (part of `make bench`); measured "
        f"{measured}. Payload: a `CommandSample` ({cmd_b} B) out, a `SensorSample` ({sen_b} B) "
        "back. Ping-pong with both processes busy-polling, "
        + (
            f"the benchmark pinned to CPU {pinned[0]} and its peer to CPU {pinned[1]}"
            if pinned
            else "unpinned"
        )
        + "; one-way = round trip / 2, as iceoryx2's own benchmarks report it. Median to max: "
        "of up to 20,000 round trips timed one by one (after criterion's run); the last column "
        "is criterion's estimate for the same ping-pong (the median of 100 batch means, so a "
        "batch that met a stall of the machine counts in full).",
        "",
    ]
    base = rtt.get("iceoryx2_rust_rust")
    uds = rtt.get("uds_rust_rust")
    rows = []
    for key, what in IPC_ROWS:
        if key not in rtt:
            continue
        r = rtt[key]
        t = timed.get(key, {})
        rows.append(
            [
                what,
                fmt_ns(r),
                fmt_ns(r / 2),
                fmt_x(r / base) if base else "n/a",
                fmt_x(r / uds) if uds else "n/a",
                fmt_ns(t.get("p99_ns")),
                fmt_ns(t.get("p999_ns")),
                fmt_ns(t.get("max_ns")),
                fmt_ns(crit.get(key)),
            ]
        )
    lines += table(
        [
            "transport",
            "RTT median",
            "one-way",
            "× iceoryx2 Rust↔Rust",
            "× UDS",
            "p99",
            "p99.9",
            "max",
            "criterion",
        ],
        rows,
    )
    load = (tails.get("loadavg_before"), tails.get("loadavg_after"))
    if all(load):
        lines += [
            "",
            f"Load average (`/proc/loadavg`) at the start and end of this benchmark: {load[0]}; "
            f"{load[1]} (the end includes the benchmark's own two busy-polling processes). The "
            "machine is shared: a ping-pong needs both cores, and any other runnable process "
            "shows up in the tail and in criterion's batch means, much less in the median.",
        ]
    lines.append("")
    lines += ports_vs_floor(rtt)

    floor = rtt.get("core_to_core_atomic")
    if base is not None:
        one_way = base / 2
        why = ""
        if one_way > ONE_WAY_TARGET_NS:
            why = f"one-way is {fmt_ns(one_way)}, {one_way / ONE_WAY_TARGET_NS:.1f}× the target."
            if floor is not None:
                why += (
                    f" The bare cache-line round trip between the two cores costs "
                    f"{fmt_ns(floor)} here ({fmt_ns(floor / 2)} one-way), so "
                    f"{floor / base * 100:.0f}% of iceoryx2's round trip is the hardware's "
                    "core-to-core latency on this virtual machine, which no shared-memory "
                    "transport goes below; the rest is iceoryx2's publish and receive path "
                    "(a sample's loan, copy and delivery through its lock-free queues, "
                    "several cache lines each way)."
                )
        verdicts.append(
            Verdict(
                "iceoryx2 Rust ↔ Rust one-way (RTT/2)",
                f"≤ {fmt_ns(ONE_WAY_TARGET_NS)}",
                fmt_ns(one_way),
                one_way <= ONE_WAY_TARGET_NS,
                why,
            )
        )
    if base is not None and uds is not None:
        ratio = base / uds
        why = ""
        if ratio > IOX_VS_UDS_TARGET:
            why = (
                f"iceoryx2's round trip is {ratio:.2f}× the Unix socket's "
                f"({fmt_ns(base)} vs {fmt_ns(uds)})."
            )
        verdicts.append(
            Verdict(
                "iceoryx2 round trip vs Unix socket round trip",
                f"≤ {IOX_VS_UDS_TARGET}×",
                f"{ratio:.2f}× ({fmt_ns(base)} vs {fmt_ns(uds)})",
                ratio <= IOX_VS_UDS_TARGET,
                why,
            )
        )
    return lines


def walk_text(summary: dict[str, Any]) -> str:
    walk = summary.get("walk") or {}
    pelvis = summary.get("pelvis") or {}
    fell = summary.get("fell")
    parts = []
    if fell is not None:
        parts.append("**fell**" if fell else "did not fall")
    if walk:
        parts.append(
            f"{walk.get('distance', 0):.2f} m forward in {walk.get('time', 0):.1f} s of WALK "
            f"({walk.get('mean_speed', 0):.3f} m/s against {walk.get('commanded_speed', 0):.3f} "
            "commanded)"
        )
    if pelvis:
        parts.append(
            f"max tilt {pelvis.get('tilt_max_deg', 0):.0f}°, final pelvis height "
            f"{pelvis.get('height_final', 0):.2f} m"
        )
    parts.append(f"final state {summary.get('final_state', '?')}")
    return "; ".join(parts)


def lockstep_section(hil: dict[str, Any] | None, ipc_rtt: float | None) -> tuple:
    lines = ["## 3. HIL, lockstep: the full loop against the sim host alone", ""]
    verdicts: list[Verdict] = []
    if not hil:
        verdicts.append(Verdict("full loop vs sim alone", "≥ 0.7×", "n/a", None))
        verdicts.append(Verdict("full loop real-time factor", "≥ 5×", "n/a", None))
        return lines + ["Not measured yet: run `make bench-hil`.", ""], verdicts
    runs = hil["lockstep"]
    alone = hil["sim_alone"]
    n = len(runs)
    rtf = hil["lockstep_rtf_median"]
    host_rtf = hil["sim_alone_host_rtf_median"]
    phys_rtf = hil["sim_alone_physics_rtf_median"]
    dur = hil["lockstep_duration"]
    lines += [
        f"Command: `make bench-hil` (`benches/hil.py`), {hil['started']}; one process at a time:",
        "",
        f"- full loop ({n}×): `{runs[0]['command']}`",
        f"- sim alone ({len(alone)}×): `{alone[0]['command']}`",
        "",
        f"Both simulate {dur:g} s of the same model (the sim config and robot that "
        "`configs/walk.toml` names); medians of the runs. The full loop is sim host + iceoryx2 "
        "+ controller, lockstep (the sim steps when the command for the last sample has "
        "arrived), without telemetry; one more run writes every telemetry file (CSV and MCAP), "
        "as `make demo` and the experiments do. Sim alone is the sim host's per-step work "
        "without IPC (physics, contact detection, the sensor sample), with a stand-in PD hold "
        "instead of the controller; physics only is `mj_step` alone.",
        "",
    ]

    def per_step_us(r: float) -> float:
        return 1e6 / r * 1e-3 if r else float("nan")

    host_step = per_step_us(host_rtf)
    rows = [
        [
            "full loop (walking)",
            fmt_x(rtf, 1),
            ", ".join(f"{r['summary']['real_time_factor']:.2f}" for r in runs),
            f"{per_step_us(rtf):.1f} µs",
            fmt_x(rtf / host_rtf),
        ],
        [
            "sim alone: sim host's per-step work",
            fmt_x(host_rtf, 1),
            ", ".join(f"{r['host_rtf']:.1f}" for r in alone),
            f"{host_step:.1f} µs",
            "1",
        ],
        [
            "sim alone: physics only",
            fmt_x(phys_rtf, 1),
            ", ".join(f"{r['physics_rtf']:.1f}" for r in alone),
            f"{per_step_us(phys_rtf):.1f} µs",
            fmt_x(phys_rtf / host_rtf),
        ],
    ]
    logged = hil.get("lockstep_telemetry")
    if logged:
        lrtf = logged["summary"]["real_time_factor"]
        rows.insert(
            1,
            [
                "full loop (walking) with telemetry (CSV + MCAP)",
                fmt_x(lrtf, 1),
                f"{lrtf:.2f}",
                f"{per_step_us(lrtf):.1f} µs",
                fmt_x(lrtf / host_rtf),
            ],
        )
    lines += table(["", "real-time factor", "runs", "wall per 1 ms step", "× sim alone"], rows)
    if logged:
        lines += [
            "",
            f"With telemetry: `{logged['command']}`. The writer thread formats every tick's "
            "record (about 80 values) as CSV and as MCAP JSON; in lockstep that is "
            f"{lrtf * 1000:.0f} records per wall second, and the thread competes with the two "
            "busy-polling processes for the two cores. In realtime mode it is 1000 records per "
            "second and costs little.",
        ]

    # The sim host's own accounting of a step in the loop (median run).
    mid = sorted(runs, key=lambda r: r["summary"]["real_time_factor"])[n // 2]
    host = mid.get("sim_host") or {}
    s = mid["summary"]
    physics, host_us, wait = host.get("physics_us"), host.get("host_us"), host.get("wait_us")
    if physics is not None and host_us is not None and wait is not None:
        alone_mid = sorted(alone, key=lambda r: r["host_rtf"])[len(alone) // 2]
        lines += [
            "",
            "Where a step's wall time goes in the loop (the sim host's accounting, median run) "
            "against the sim host alone:",
            "",
        ]
        lines += table(
            ["per step", "in the loop", "alone"],
            [
                [
                    "physics (`mj_step`)",
                    f"{physics:.1f} µs",
                    f"{alone_mid['physics_step_us']:.1f} µs",
                ],
                [
                    "rest of the sim host's step (contacts, sample, IPC calls)",
                    f"{host_us:.1f} µs",
                    f"{alone_mid['host_step_us'] - alone_mid['physics_step_us']:.1f} µs",
                ],
                ["waiting for the controller's command", f"{wait:.1f} µs", "0"],
                [
                    "controller compute per tick (p50, its own clock)",
                    fmt_ns(s["compute_ns"]["p50"]),
                    "",
                ],
            ],
        )
    lines += [
        "",
        "Walk in these runs: "
        + "; ".join(f"run {k + 1}: {walk_text(r['summary'])}" for k, r in enumerate(runs))
        + ".",
        "",
    ]
    digests = {r["summary"].get("trajectory_digest") for r in runs}
    if len(digests) == 1 and n > 1:
        lines += [f"The {n} runs' trajectory digests are identical (deterministic lockstep).", ""]

    ratio = rtf / host_rtf
    why = ""
    if ratio < LOOP_VS_ALONE_TARGET and physics is not None and wait is not None:
        total = per_step_us(rtf)
        why = (
            f"the loop's step takes {total:.1f} µs against {host_step:.1f} µs alone: "
            f"{host_us:.1f} µs of the sim host's own Python work per step (reading the command, "
            f"filling the sample, the IPC calls) and {wait:.1f} µs waiting for the command"
        )
        if ipc_rtt is not None:
            why += (
                f", of which the Rust ↔ Python round trip is {fmt_ns(ipc_rtt)} (§2) and the "
                f"controller's tick {fmt_ns(s['compute_ns']['p50'])}"
            )
        why += (
            ". Physics is a small model's ~20 µs, so a fixed ~15 µs of per-step exchange in "
            "Python weighs heavily; a C or Rust host (or a robot) would not pay it."
        )
    verdicts.append(
        Verdict(
            "full loop vs sim alone (lockstep real-time factor)",
            f"≥ {LOOP_VS_ALONE_TARGET}×",
            f"{ratio:.2f}× ({rtf:.1f}× vs {host_rtf:.1f}×)",
            ratio >= LOOP_VS_ALONE_TARGET,
            why,
        )
    )
    verdicts.append(
        Verdict(
            "full loop real-time factor (lockstep)",
            f"≥ {LOOP_RTF_TARGET:g}×",
            f"{rtf:.1f}×",
            rtf >= LOOP_RTF_TARGET,
            ""
            if rtf >= LOOP_RTF_TARGET
            else f"{per_step_us(rtf):.0f} µs per simulated ms; see the row above.",
        )
    )
    return lines, verdicts


def realtime_section(hil: dict[str, Any] | None) -> tuple:
    lines = ["## 4. HIL, realtime: the 1 kHz loop on the wall clock", ""]
    verdicts: list[Verdict] = []
    goal_missed = f"≤ {MISSED_VS_FLOOR_TARGET:g}× cyclictest's late share"
    goal_p99 = f"≤ {P99_VS_FLOOR_TARGET:g}× cyclictest's p99"
    if not hil:
        verdicts.append(Verdict("realtime missed ticks", goal_missed, "n/a", None))
        return lines + ["Not measured yet: run `make bench-hil`.", ""], verdicts
    runs = [("ordinary process", hil["realtime"])]
    if hil.get("realtime_fifo"):
        runs.append(("SCHED_FIFO 80, mlockall, pinned to CPU 1", hil["realtime_fifo"]))
    lines += [
        f"Command: `make bench-hil` (`benches/hil.py`), {hil['started']}:",
        "",
        *[f"- {what}: `{rt['command']}`" for what, rt in runs],
        *[
            f"- the machine's floor, right before the {what} run: `{rt['cyclictest']['command']}`"
            for what, rt in runs
            if rt.get("cyclictest")
        ],
        "",
        "Both processes paced by the clock at 1 kHz (the controller on absolute "
        "`clock_nanosleep` deadlines, skipping a slot after an overrun rather than catching "
        "up; the sim host with zero-order hold of the last command), telemetry (CSV and MCAP) "
        "written. First as an ordinary user process (the config's defaults: no realtime "
        "set-up), then with the `[realtime]` set-up a robot would run with: SCHED_FIFO for the "
        "control thread, memory locked, the thread pinned; the sim host stays an ordinary "
        "process in both.",
        "",
    ]
    rows = []
    floor_rows = []
    for what, rt in runs:
        s = rt["summary"]
        lat, comp = s["lateness_ns"], s["compute_ns"]
        slots = s.get("slots") or (s["ticks"] + s["missed_ticks"])
        missed = s["missed_ticks"]
        frac = missed / slots if slots else float("nan")
        rows.append(
            [
                what,
                fmt_ns(lat["p50"]),
                fmt_ns(lat["p99"]),
                fmt_ns(lat["p999"]),
                fmt_ns(lat["max"]),
                fmt_ns(comp["p50"]),
                fmt_ns(comp["max"]),
                f"{missed} of {slots} ({frac * 100:.3f}%)",
                str(s.get("link_losses", 0)),
                str(s.get("link_gaps", "n/a")),
                str(s.get("safe_stops", "n/a")),
            ]
        )
        floor = rt.get("cyclictest")
        if not floor:
            for kind, goal in (("missed ticks", goal_missed), ("lateness p99", goal_p99)):
                verdicts.append(Verdict(f"realtime {kind} ({what})", goal, "no cyclictest", None))
            continue
        share = floor["late_share"]
        missed_ratio = frac / share if share > 0 else (0.0 if frac == 0 else float("inf"))
        p99_ratio = lat["p99"] / (floor["p99_us"] * 1e3) if floor["p99_us"] else float("inf")
        floor_rows.append(
            [
                what,
                f"{fmt_ns(lat['p50'])} / {fmt_ns(floor['p50_us'] * 1e3)}",
                f"{fmt_ns(lat['p99'])} / {fmt_ns(floor['p99_us'] * 1e3)} ({p99_ratio:.2f}×)",
                f"{fmt_ns(lat['p999'])} / {fmt_ns(floor['p999_us'] * 1e3)}",
                f"{fmt_ns(lat['max'])} / {fmt_ns(floor['max_us'] * 1e3)}",
                f"{frac * 100:.3f}% / {share * 100:.3f}% ({missed_ratio:.2f}×)",
            ]
        )
        why_missed = (
            f"{missed} slots of {slots} were skipped after late wake-ups, {missed_ratio:.2f}× "
            f"the share of cyclictest's wake-ups at least a period late in the same run "
            f"({floor['late_by_a_period']} of {floor['wakeups']}): the loop was delayed more "
            "often than a bare timer thread is on this machine (the sim host and the telemetry "
            "writer share its two cores)."
        )
        verdicts.append(
            Verdict(
                f"realtime missed ticks ({what})",
                goal_missed,
                f"{missed_ratio:.2f}× ({frac * 100:.3f}% vs {share * 100:.3f}%)",
                missed_ratio <= MISSED_VS_FLOOR_TARGET,
                why_missed,
            )
        )
        verdicts.append(
            Verdict(
                f"realtime lateness p99 ({what})",
                goal_p99,
                f"{p99_ratio:.2f}× ({fmt_ns(lat['p99'])} vs {fmt_ns(floor['p99_us'] * 1e3)})",
                p99_ratio <= P99_VS_FLOOR_TARGET,
                f"the loop's p99 wake-up lateness is {p99_ratio:.2f}× cyclictest's in the same "
                "run: beyond the timer's own lateness, the loop's wake-ups wait for the sim "
                "host's and the telemetry writer's turns on the two cores.",
            )
        )
    lines += table(
        [
            "",
            "lateness p50",
            "p99",
            "p99.9",
            "max",
            "compute p50",
            "max",
            "missed ticks",
            "link losses",
            "link gaps",
            "safe stops",
        ],
        rows,
    )
    lines.append("")
    if floor_rows:
        lines += [
            "The machine's floor: `cyclictest` (rt-tests) alone, with the same period, policy, "
            "CPU and duration, right before each run. Loop / cyclictest; missed ticks against "
            "the share of cyclictest's wake-ups at least one period late (what makes the loop "
            "skip a slot). Targets: missed ticks at most "
            f"{MISSED_VS_FLOOR_TARGET:g}× that share, lateness p99 at most "
            f"{P99_VS_FLOOR_TARGET:g}× cyclictest's.",
            "",
        ]
        lines += table(
            ["", "lateness p50", "p99 (ratio)", "p99.9", "max", "missed / late share (ratio)"],
            floor_rows,
        )
        lines.append("")
    for what, rt in runs:
        host = rt.get("sim_host") or {}
        setup = "; ".join(line.split("realtime set-up: ", 1)[-1] for line in rt.get("log", []))
        text = f"{what.capitalize()}: walk: {walk_text(rt['summary'])}"
        if setup:
            text += f"; controller log: {setup}"
        if host:
            text += (
                f"; sim host: {host.get('steps')} steps, missed slots "
                f"{host.get('missed_slots')}, stale commands {host.get('stale')}, damping holds "
                f"{host.get('holds')}"
            )
        s = rt["summary"]
        if "link_gaps" in s:
            text += (
                f"; link gaps {s['link_gaps']} ({s['ridden_through_ticks']} ticks ridden "
                f"through), safe stops {s['safe_stops']} (last: {s['safe_stop_reason']})"
            )
        lines += [text + ".", ""]
    return lines, verdicts


def soak_section(soak: dict[str, Any] | None) -> tuple:
    lines = ["## 5. Soak: ten minutes in realtime mode (issue 8)", ""]
    verdicts: list[Verdict] = []
    if not soak:
        verdicts.append(Verdict("soak: non-finite values", "0", "n/a", None))
        return lines + ["Not measured yet: run `make soak`.", ""], verdicts
    slots = soak.get("slots") or (soak["ticks"] + soak["missed_ticks"])
    missed = soak["missed_ticks"]
    frac = missed / slots if slots else float("nan")
    lat, comp = soak["lateness_ns"], soak["compute_ns"]
    nonfinite = soak["nonfinite_commands_replaced"] + soak["mcap_nulls"]
    lines += [
        f"Command: `make soak` (`tests/daemon.rs`, `soak_ten_minutes_realtime`), "
        f"{stamp(RESULTS / 'soak' / 'soak.json')}: `dmpwalk run --realtime` with "
        f"`configs/stand.toml` for {soak['seconds']:.0f} s beside a realtime sim host, walking "
        "15 s of every minute on command, MCAP telemetry of every tick; RSS of the controller "
        "sampled from `/proc/PID/status`.",
        "",
    ]
    lines += table(
        ["", "value"],
        [
            ["ticks / slots", f"{soak['ticks']} / {slots}"],
            ["missed ticks", f"{missed} ({frac * 100:.3f}%)"],
            [
                "wake-up lateness p50 / p99.9 / max",
                " / ".join(fmt_ns(lat[k]) for k in ("p50", "p999", "max")),
            ],
            ["compute p50 / max", f"{fmt_ns(comp['p50'])} / {fmt_ns(comp['max'])}"],
            ["non-finite commands replaced", str(soak["nonfinite_commands_replaced"])],
            ["non-finite values in the MCAP telemetry", str(soak["mcap_nulls"])],
            ["samples rejected", str(soak["samples_rejected"])],
            ["link losses", str(soak["link_losses"])],
            [
                "telemetry records written / dropped",
                f"{soak['telemetry_records']} / {soak['telemetry_dropped']}",
            ],
            ["RSS after 1 s / max", f"{soak['rss_kib_after_1s']} KiB / {soak['rss_kib_max']} KiB"],
            ["RSS growth after the first second", f"{soak['rss_growth_kib']} KiB"],
            ["RSS growth after 20 s", f"{soak['rss_growth_after_20s_kib']} KiB"],
        ],
    )
    lines += [
        "",
        "Growth in the first seconds is the telemetry writer's bounded buffers (the MCAP "
        "writer's compressed chunk) reaching their working size; after that only the MCAP "
        "chunk index grows, one small entry per 4 MiB chunk.",
        "",
    ]
    verdicts.append(Verdict("soak: non-finite values", "0", str(nonfinite), nonfinite == 0))
    verdicts.append(
        Verdict(
            "soak: RSS growth after warm-up",
            "≤ 256 KiB",
            f"{soak['rss_growth_after_20s_kib']} KiB",
            soak["rss_growth_after_20s_kib"] <= 256,
        )
    )
    return lines, verdicts


# --------------------------------------------------------------------------------------------


def render() -> str:
    est = criterion_estimates()
    hil = read_json(RESULTS / "hil.json")
    verdicts: list[Verdict] = []
    compute = compute_section(est, verdicts)
    ipc = ipc_section(est, verdicts)
    py_rtt = est.get("ipc_round_trip/iceoryx2_rust_python")
    lockstep, v3 = lockstep_section(hil, py_rtt.median_ns if py_rtt else None)
    realtime, v4 = realtime_section(hil)
    soak, v5 = soak_section(read_json(RESULTS / "soak" / "soak.json"))
    verdicts += v3 + v4 + v5

    lines = [
        "# dmpwalk benchmarks",
        "",
        "Generated by `benches/report.py` (run at the end of `make bench` and of "
        f"`make bench-hil`) on {time.strftime('%Y-%m-%d %H:%M %Z')}. Do not edit by hand: "
        "regenerate. Absolute times are this machine's; the ratios beside them are what carries "
        "over to another.",
        "",
        "## Machine",
        "",
        *machine(),
        "",
        "## Targets",
        "",
    ]
    lines += table(
        ["target", "goal", "measured (median)", ""],
        [[v.what, v.goal, v.measured, verdict_text(v)] for v in verdicts],
        text_last=True,
    )
    missed = [v for v in verdicts if v.met is False]
    if missed:
        lines += ["", "Why the missed targets are missed:", ""]
        lines += [f"- **{v.what}**: {v.why}" for v in missed]
    notes = Path(__file__).with_name("NOTES.md")
    if notes.exists():
        lines += ["", notes.read_text().strip()]
    ipc_floor = ipc_floor_section(read_json(Path(__file__).with_name("ipc_floor.json")))
    lines += ["", *compute, *ipc, *ipc_floor, *lockstep, *realtime, *soak]
    # The robustness protocol is not a speed benchmark and has its own command (`make
    # robustness`), and the trial runner's figures need a Ray head started by hand (`make
    # bench-sweep BENCH_RAY=...`): their last quoted runs are kept beside the benchmarks.
    for kept in ("robustness.md", "sweep.md"):
        section = Path(__file__).with_name(kept)
        if section.exists():
            lines += ["", section.read_text().strip()]
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(ROOT / "BENCHMARKS.md"), help="where to write")
    args = p.parse_args()
    text = render()
    Path(args.out).write_text(text)
    print(f"report: wrote {os.path.relpath(args.out, ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
