"""The Ray executor of the trial runner: ``python -m sim_host.lab.ray_sweep --address ADDRESS``.

``dmpwalk <sweep command> --ray ADDRESS`` starts this driver and talks to it in JSON lines. The
runner keeps everything else (which trials are left, the journal, the one results file, the
record checks); this module only moves trials to the cluster's nodes and their outcomes back.

Protocol (one JSON object per line):

- driver → runner, first: ``{"event": "connected", "address", "nodes", "cpus"}`` once the
  cluster answered, or ``{"event": "error", "message"}`` and exit :data:`EXIT_UNREACHABLE`
  when it did not within ``--connect-timeout`` seconds.
- runner → driver: one job per trial (:func:`run_trial`'s argument), then end of input.
- driver → runner: ``{"event": "result", ...}`` (:func:`run_trial`'s reply) as each trial ends,
  in the order they end; the driver exits 0 after the last.

A task runs ``dmpwalk trial`` on its node, so both processes of a trial (controller and sim host)
are on that node: iceoryx2's shared memory is per node. On SIGINT or SIGTERM the running tasks
are cancelled (their workers are killed, and each trial, started with ``--parent-pid``, stops
without a record), nothing more is reported, and the driver exits :data:`EXIT_INTERRUPTED`.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

#: Exit code when the cluster cannot be reached (the runner reports it with the address).
EXIT_UNREACHABLE = 3
#: Exit code after SIGINT/SIGTERM (as a shell reports SIGINT).
EXIT_INTERRUPTED = 130
#: Default bound on reaching the cluster (s): Ray's own retries to an address where no cluster
#: answers take minutes; a head on a reachable network answers in a few seconds.
CONNECT_TIMEOUT_S = 30.0
#: Bound on the TCP probe of a ``host:port`` address (s), within the connect timeout.
PROBE_TIMEOUT_S = 5.0
#: CPUs a trial holds on its node: its lockstep loop blocks on wake-ups (LOCKSTEP_WAIT
#: below), so the controller and the sim host take turns and keep about one core busy, as one
#: worker of a local pool of a worker per core does.
TRIAL_CPUS = 1
#: How a trial's lockstep loop waits (`dmpwalk trial --lockstep-wait`): tasks share their
#: node's cores, so they block on each other's wake-ups.
LOCKSTEP_WAIT = "block"
#: How long the driver waits for its cancelled tasks to end (s): Ray kills their workers at
#: once; a few seconds on a loaded node.
CANCEL_WAIT_S = 10.0
#: How often the result loop looks at the stop flag (s).
POLL_S = 0.2
#: What a trial writes into its directory (the Rust runner's trial::SPEC_FILE, RECORD_FILE and
#: LOG_FILE).
SPEC_FILE = "spec.json"
RECORD_FILE = "record.json"
LOG_FILE = "trial.log"


def run_trial(job: dict[str, Any]) -> dict[str, Any]:
    """Runs one trial on this node and returns its reply.

    ``job``: ``index`` (echoed), ``exe`` (the ``dmpwalk`` binary), ``cwd`` (the runner's working
    directory: the spec's relative paths resolve there), ``dir`` (the trial's directory),
    ``prefix`` (its iceoryx2 service prefix) and ``spec`` (the spec's JSON text, written as is:
    its hash is the runner's).

    The reply: ``index``, ``node`` (host name and address), ``exit`` (the trial's exit code, or
    None when it did not start), ``record`` (``record.json``'s text, or None) and ``error`` (why
    the trial could not start, or None). The record is checked by the runner, not here.
    """
    reply: dict[str, Any] = {
        "index": job["index"],
        "node": node_name(),
        "exit": None,
        "record": None,
        "error": None,
    }
    exe, cwd, out = Path(job["exe"]), Path(job["cwd"]), Path(job["dir"])
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        reply["error"] = f"the dmpwalk binary {exe} is missing (or not executable) on this node"
        return reply
    if not cwd.is_dir():
        reply["error"] = f"the runner's working directory {cwd} is missing on this node"
        return reply
    spec, record, log = out / SPEC_FILE, out / RECORD_FILE, out / LOG_FILE
    try:
        out.mkdir(parents=True, exist_ok=True)
        record.unlink(missing_ok=True)
        spec.write_text(job["spec"] + "\n")
        log_file = open(log, "wb")  # noqa: SIM115 (the trial writes it; closed below)
    except OSError as e:
        reply["error"] = f"cannot prepare the trial directory {out}: {e}"
        return reply
    cmd = [str(exe), "trial", "--spec", str(spec), "--out", str(out)]
    # A cancelled task's worker is killed; the trial then stops as under the local runner
    # (SIGTERM: no record) instead of running on without anyone to report to.
    cmd += ["--service-prefix", job["prefix"], "--parent-pid", str(os.getpid())]
    cmd += ["--lockstep-wait", LOCKSTEP_WAIT]
    with log_file:
        try:
            proc = subprocess.Popen(
                cmd,
                cwd=cwd,
                stdin=subprocess.DEVNULL,
                stdout=log_file,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        except OSError as e:
            reply["error"] = f"cannot start {exe} trial: {e}"
            return reply
        reply["exit"] = proc.wait()
    if record.is_file():
        reply["record"] = record.read_text()
    return reply


def node_name() -> str:
    """This node as a person finds it: host name and address."""
    host = socket.gethostname()
    try:
        import ray

        return f"{host} ({ray.util.get_node_ip_address()})"
    except Exception:
        return host


def probe(address: str, timeout: float) -> str | None:
    """Why a ``host:port`` address cannot be reached over TCP, or None (also for ``auto``)."""
    if address == "auto" or "://" in address:
        return None
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        return f"not an address: expected HOST:PORT or auto, got {address!r}"
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            return None
    except OSError as e:
        return f"no Ray head answers there ({e})"


def connect(address: str, timeout: float) -> dict[str, Any]:
    """Connects this process to the cluster at ``address``; raises ConnectionError."""
    why = probe(address, min(PROBE_TIMEOUT_S, timeout))
    if why is not None:
        raise ConnectionError(why)
    import ray

    outcome: dict[str, Any] = {}

    def attempt() -> None:
        try:
            # Workers' output stays in the cluster's logs: stdout is this protocol.
            ray.init(address=address, log_to_driver=False, configure_logging=False)
            outcome["ok"] = True
        except Exception as e:  # Ray raises several types for an absent cluster.
            outcome["error"] = f"{type(e).__name__}: {e}"

    t = threading.Thread(target=attempt, daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        raise ConnectionError(f"the cluster did not answer within {timeout:g} s")
    if "error" in outcome:
        raise ConnectionError(outcome["error"])
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    return {"nodes": len(nodes), "cpus": ray.cluster_resources().get("CPU", 0)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim_host.lab.ray_sweep", description=__doc__)
    p.add_argument("--address", required=True, help="the Ray head (HOST:PORT) or auto")
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=CONNECT_TIMEOUT_S,
        help=f"seconds to reach the cluster (default {CONNECT_TIMEOUT_S:g})",
    )
    args = p.parse_args(argv)
    # The protocol has stdout to itself: anything else that prints (Ray, a library) goes to
    # stderr, which the runner keeps for its error messages.
    proto = os.fdopen(os.dup(sys.stdout.fileno()), "w", buffering=1)
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())

    def send(message: dict[str, Any]) -> None:
        proto.write(json.dumps(message) + "\n")

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        info = connect(args.address, args.connect_timeout)
    except ConnectionError as e:
        send({"event": "error", "message": str(e)})
        proto.close()
        # A connection attempt that hangs in Ray's own threads must not keep the process.
        os._exit(EXIT_UNREACHABLE)
    send({"event": "connected", "address": args.address, **info})
    import ray

    task = ray.remote(num_cpus=TRIAL_CPUS, max_retries=0)(run_trial)
    jobs = [json.loads(line) for line in sys.stdin if line.strip()]
    pending = {task.remote(job): job["index"] for job in jobs}
    while pending and not stop.is_set():
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
        for ref in ready:
            index = pending.pop(ref)
            try:
                reply = ray.get(ref)
            except Exception as e:  # the task itself failed (e.g. its node was lost)
                reply = {"index": index, "node": None, "exit": None, "record": None}
                reply["error"] = f"the Ray task failed: {type(e).__name__}: {e}"
            send({"event": "result", **reply})
    code = 0
    if pending:
        code = EXIT_INTERRUPTED
        # Not force=False: Ray 2.40 does not interrupt a task blocked in a wait that way.
        for ref in pending:
            ray.cancel(ref, force=True)
        deadline = time.monotonic() + CANCEL_WAIT_S
        left = list(pending)
        while left and time.monotonic() < deadline:
            _, left = ray.wait(left, num_returns=len(left), timeout=POLL_S)
    ray.shutdown()
    proto.close()
    return code


if __name__ == "__main__":
    sys.exit(main())
