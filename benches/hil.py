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
   ``configs/.bench-fifo.toml``): wake-up lateness, compute time, missed ticks.

Every run has its own service prefix and a timeout; on a timeout the run's process group (the
process started here and the sim host it started) is killed. The figures go to
``target/bench-results/hil.json``; ``benches/report.py`` turns them into BENCHMARKS.md.

Usage: ``.venv/bin/python benches/hil.py [--runs 3] [--lockstep 20] [--realtime 60]``
"""

from __future__ import annotations

import argparse
import json
import os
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
    realtime = hil(args.realtime, True, "realtime")
    fifo = hil(args.realtime, True, "realtime-fifo", config=fifo_config())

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
        f"figures in {path.relative_to(ROOT)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
