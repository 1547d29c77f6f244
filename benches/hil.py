"""The HIL loop's own figures for BENCHMARKS.md (``make bench-hil``).

In one run, one process at a time:

1. lockstep: ``dmpwalk hil --telemetry none`` (sim host + iceoryx2 + controller) for 20 s of
   simulated walking, three times; the real-time factor of the full loop and the sim host's
   per-step breakdown; then once more with every telemetry file written (CSV and MCAP), whose
   writer thread shares the two cores with the loop;
2. sim alone: ``python -m sim_host --sim-alone`` stepping the same model (the sim config and the
   robot that ``configs/walk.toml`` names) for the same 20 s with no IPC, three times;
3. realtime: ``dmpwalk hil --realtime`` for 60 s of walking with telemetry, as an ordinary
   process (the config's default: no realtime set-up), then 60 s more with ``[realtime]``
   SCHED_FIFO priority 80, mlockall and the control thread pinned to CPU 1 (a config variant,
   ``configs/.bench-fifo.toml``): wake-up lateness, compute time, missed ticks;
4. the machine's floor: right before each realtime run, ``cyclictest`` (Debian's rt-tests) with
   the same period, policy (SCHED_OTHER, or SCHED_FIFO at the run's priority with ``-p``, on the
   run's CPU with ``-a``) and duration: its wake-up lateness percentiles and the share of
   wake-ups at least one period late, the floor the loop's lateness and missed ticks are judged
   against (``benches/report.py``).

Every run has its own service prefix and a timeout; on a timeout the run's process group (the
process started here and the sim host it started) is killed. The figures go to
``target/bench-results/hil.json``; ``benches/report.py`` turns them into BENCHMARKS.md.

Usage: ``.venv/bin/python benches/hil.py [--runs 3] [--lockstep 20] [--realtime 60]``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CONFIG = Path("configs/walk.toml")
BIN = Path("target/release/dmpwalk")
RESULTS = ROOT / "target" / "bench-results"


def loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().strip()
    except OSError:
        return ""


def run_bounded(cmd: list[str], timeout: float) -> tuple[int, str, str, float]:
    """Runs ``cmd`` in its own process group; kills that group after ``timeout`` seconds."""
    t0 = time.monotonic()
    p = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        sys.exit(f"bench-hil: timed out after {timeout:g} s: {' '.join(cmd)}\n{err[-3000:]}")
    return p.returncode, out, err, time.monotonic() - t0


def json_lines(text: str) -> list[dict[str, Any]]:
    """The JSON objects printed one per line (the sim host's exit line among the logs)."""
    found = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{") and line.endswith("}"):
            try:
                found.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return found


def sim_config() -> tuple[Path, Path]:
    """The sim config and robot file that the walk config makes ``dmpwalk hil`` start."""
    cfg_path = ROOT / CONFIG
    with cfg_path.open("rb") as f:
        cfg = tomllib.load(f)
    base = cfg_path.parent
    return (base / cfg["sim"]["config"]).resolve(), (base / cfg["robot"]).resolve()


def fifo_config() -> Path:
    """``configs/walk.toml`` with the realtime set-up a robot would run with (git-ignored)."""
    text = (ROOT / CONFIG).read_text()
    wanted = {
        "fifo_priority = 0 ": "fifo_priority = 80",
        "lock_memory = false": "lock_memory = true ",
        "cpu = -1 ": "cpu = 1  ",
    }
    for old, new in wanted.items():
        if old not in text:
            sys.exit(f"bench-hil: {CONFIG} has no `{old.strip()}` in [realtime] to replace")
        text = text.replace(old, new, 1)
    path = CONFIG.with_name(".bench-fifo.toml")
    (ROOT / path).write_text(text)
    return path


def hil(
    duration: float,
    realtime: bool,
    tag: str,
    telemetry: str = "all",
    config: Path = CONFIG,
) -> dict[str, Any]:
    out_dir = RESULTS / "hil" / tag
    prefix = f"bench-hil-{tag}-{os.getpid()}"
    cmd = [str(BIN), "hil", "--config", str(config), "--duration", f"{duration:g}"]
    if realtime:
        cmd.append("--realtime")
    cmd += ["--out", str(out_dir.relative_to(ROOT)), "--telemetry", telemetry]
    cmd += ["--service-prefix", prefix]
    load = loadavg()
    print(f"bench-hil: {' '.join(cmd)}", flush=True)
    code, out, err, wall = run_bounded(cmd, timeout=3 * duration + 120)
    if code != 0:
        sys.exit(f"bench-hil: exit {code}: {' '.join(cmd)}\n{err[-3000:]}")
    summary = json.loads((out_dir / "summary.json").read_text())
    host = [j for j in json_lines(out) if j.get("mode") in ("lockstep", "realtime")]
    return {
        "command": " ".join(cmd),
        "telemetry": telemetry,
        "loadavg_before": load,
        "process_wall": wall,
        "log": [line for line in err.splitlines() if "realtime set-up" in line],
        "summary": summary,
        "sim_host": host[-1] if host else None,
    }


def sim_alone(duration: float) -> dict[str, Any]:
    config, robot = sim_config()
    cmd = [
        ".venv/bin/python",
        "-m",
        "sim_host",
        "--config",
        os.path.relpath(config, ROOT),
        "--robot",
        os.path.relpath(robot, ROOT),
        "--sim-alone",
        "--duration",
        f"{duration:g}",
    ]
    load = loadavg()
    print(f"bench-hil: {' '.join(cmd)}", flush=True)
    code, out, err, _ = run_bounded(cmd, timeout=10 * duration + 60)
    lines = [j for j in json_lines(out) if j.get("mode") == "sim-alone"]
    if code != 0 or not lines:
        sys.exit(f"bench-hil: exit {code}: {' '.join(cmd)}\n{err[-3000:]}")
    return {"command": " ".join(cmd), "loadavg_before": load} | lines[-1]


#: cyclictest's histogram range (µs): 20 ms, past every stall seen on this machine; later
#: wake-ups are counted as overflows (and as late by more than a period).
CYCLICTEST_HISTOGRAM_US = 20000


def realtime_setup(config: Path) -> dict[str, Any]:
    """The control period (µs) and ``[realtime]`` set-up of a controller config."""
    with (ROOT / config).open("rb") as f:
        cfg = tomllib.load(f)
    return {
        "period_us": round(1e6 / cfg["loop"]["rate_hz"]),
        "fifo_priority": cfg["realtime"]["fifo_priority"],
        "cpu": cfg["realtime"]["cpu"],
    }


def quantile(hist: dict[int, int], total: int, q: float, overflow_at: int) -> int:
    """The smallest value v with at least q of the samples at or below it (as hdrhistogram's
    ``value_at_quantile``); samples past the histogram count as ``overflow_at``."""
    need = q * total
    seen = 0
    for v in sorted(hist):
        seen += hist[v]
        if seen >= need:
            return v
    return overflow_at


def parse_cyclictest(text: str, period_us: int) -> dict[str, Any]:
    """Figures from ``cyclictest -q -h N`` output (one thread): a histogram of wake-up
    latencies in 1 µs buckets (``NNNNNN count`` lines), then ``# Total:``, ``# Max Latencies:``
    and ``# Histogram Overflows:`` (wake-ups later than the histogram's range)."""
    hist: dict[int, int] = {}
    fields: dict[str, int] = {}
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("#"):
            key, _, value = line[1:].partition(":")
            words = value.split()
            if words and words[0].isdigit():
                fields[key.strip()] = int(words[0])
            continue
        parts = line.split()
        if len(parts) == 2 and parts[0].isdigit() and parts[1].isdigit() and int(parts[1]):
            hist[int(parts[0])] = int(parts[1])
    for key in ("Total", "Max Latencies", "Histogram Overflows"):
        if key not in fields:
            raise ValueError(f"cyclictest output has no `# {key}:` line:\n{text[-2000:]}")
    overflows = fields["Histogram Overflows"]
    in_range = fields["Total"]
    if sum(hist.values()) != in_range:
        raise ValueError(
            f"cyclictest histogram sums to {sum(hist.values())}, its `# Total:` says {in_range}"
        )
    total = in_range + overflows
    max_us = fields["Max Latencies"]
    late = overflows + sum(n for v, n in hist.items() if v >= period_us)
    return {
        "wakeups": total,
        "p50_us": quantile(hist, total, 0.50, max_us),
        "p99_us": quantile(hist, total, 0.99, max_us),
        "p999_us": quantile(hist, total, 0.999, max_us),
        "max_us": max_us,
        "overflows": overflows,
        "late_by_a_period": late,
        "late_share": late / total if total else float("nan"),
    }


def cyclictest(duration: float, config: Path) -> dict[str, Any]:
    """cyclictest with the period, policy, CPU and duration of a realtime run of ``config``."""
    rt = realtime_setup(config)
    loops = round(duration * 1e6 / rt["period_us"])
    cmd = ["cyclictest", "-m", "-i", str(rt["period_us"]), "-l", str(loops), "-q"]
    cmd += ["-h", str(CYCLICTEST_HISTOGRAM_US)]
    if rt["fifo_priority"] > 0:
        cmd += ["-p", str(rt["fifo_priority"])]
    if rt["cpu"] >= 0:
        cmd += ["-a", str(rt["cpu"])]
    load = loadavg()
    print(f"bench-hil: {' '.join(cmd)}", flush=True)
    code, out, err, wall = run_bounded(cmd, timeout=3 * duration + 60)
    if code != 0:
        sys.exit(f"bench-hil: exit {code}: {' '.join(cmd)}\n{err[-3000:]}")
    try:
        figures = parse_cyclictest(out, rt["period_us"])
    except ValueError as e:
        sys.exit(f"bench-hil: {' '.join(cmd)}: {e}")
    return {"command": " ".join(cmd), "loadavg_before": load, "wall": wall} | rt | figures


def median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3, help="lockstep and sim-alone runs (median)")
    p.add_argument("--lockstep", type=float, default=20.0, help="simulated seconds per run")
    p.add_argument("--realtime", type=float, default=60.0, help="wall seconds of realtime mode")
    args = p.parse_args()
    if not (ROOT / BIN).exists():
        sys.exit(f"bench-hil: {BIN} not built (make build)")
    RESULTS.mkdir(parents=True, exist_ok=True)
    started = time.strftime("%Y-%m-%d %H:%M:%S %Z")

    lockstep = [hil(args.lockstep, False, f"lockstep-{k}", "none") for k in range(args.runs)]
    logged = hil(args.lockstep, False, "lockstep-telemetry", "all")
    alone = [sim_alone(args.lockstep) for _ in range(args.runs)]
    if shutil.which("cyclictest") is None:
        sys.exit("bench-hil: no cyclictest: apt-get install rt-tests (make bench-hil does as root)")
    floor = cyclictest(args.realtime, CONFIG)
    realtime = hil(args.realtime, True, "realtime")
    fifo_cfg = fifo_config()
    floor_fifo = cyclictest(args.realtime, fifo_cfg)
    fifo = hil(args.realtime, True, "realtime-fifo", config=fifo_cfg)
    realtime["cyclictest"] = floor
    fifo["cyclictest"] = floor_fifo

    doc = {
        "started": started,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "config": str(CONFIG),
        "lockstep_duration": args.lockstep,
        "realtime_duration": args.realtime,
        "lockstep": lockstep,
        "lockstep_rtf_median": median([r["summary"]["real_time_factor"] for r in lockstep]),
        "lockstep_telemetry": logged,
        "sim_alone": alone,
        "sim_alone_host_rtf_median": median([r["host_rtf"] for r in alone]),
        "sim_alone_physics_rtf_median": median([r["physics_rtf"] for r in alone]),
        "realtime": realtime,
        "realtime_fifo": fifo,
    }
    path = RESULTS / "hil.json"
    path.write_text(json.dumps(doc, indent=2) + "\n")
    print(
        f"bench-hil: lockstep {doc['lockstep_rtf_median']:.2f}x real time, sim alone "
        f"{doc['sim_alone_host_rtf_median']:.1f}x; realtime missed "
        f"{realtime['summary']['missed_ticks']} of {realtime['summary']['slots']} slots, with "
        f"SCHED_FIFO {fifo['summary']['missed_ticks']} of {fifo['summary']['slots']}; "
        f"cyclictest late by a period {floor['late_share'] * 100:.3f}% "
        f"(SCHED_FIFO {floor_fifo['late_share'] * 100:.3f}%); "
        f"figures in {path.relative_to(ROOT)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
