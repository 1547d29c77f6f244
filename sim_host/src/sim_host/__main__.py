"""``python -m sim_host``: the biped in MuJoCo, as the controller's hardware interface.

Logs go to stderr with a ``sim_host:`` prefix; at exit one JSON line with the run's figures goes
to stdout. Exit codes: 0 done (duration reached, or SIGTERM/SIGINT), 1 runtime failure (IPC
set-up, schema mismatch with the peer, model), 2 bad config or arguments, 3 no controller
within ``pacing.connect_timeout``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

from .simulation.config import TIMESTEP, load_config, with_command_timeout, with_mode
from .simulation.strict_toml import ConfigError

EXIT_OK = 0
EXIT_RUNTIME = 1
EXIT_CONFIG = 2
EXIT_NO_CONTROLLER = 3

log = logging.getLogger("sim_host")


def _setup_logging() -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("sim_host: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(logging.INFO)
    log.propagate = False


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m sim_host",
        description="MuJoCo sim host of the dmpwalk biped: publishes <prefix>/sensor, "
        "applies <prefix>/command.",
        epilog="Exit codes: 0 done, 1 runtime failure (IPC, schema mismatch, model), "
        "2 bad config or arguments, 3 no controller within pacing.connect_timeout.",
    )
    p.add_argument("--config", required=True, help="sim config TOML (e.g. configs/sim/flat.toml)")
    p.add_argument("--robot", help="robot.toml to use instead of the one the config names")
    p.add_argument(
        "--service-prefix", default="dmpwalk", help="iceoryx2 service prefix (default: dmpwalk)"
    )
    p.add_argument(
        "--realtime", action="store_true", help="pace by the wall clock at 1 kHz (else: config)"
    )
    p.add_argument(
        "--duration", type=float, help="stop after this much simulated time (s); default: run on"
    )
    p.add_argument(
        "--command-timeout",
        type=float,
        help="seconds without a fresh command before the damping hold (else: config)",
    )
    p.add_argument("--viewer", action="store_true", help="open the MuJoCo viewer (needs a display)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--echo",
        action="store_true",
        help="benchmark: answer each command at once with a sensor sample of its seq, no physics",
    )
    mode.add_argument(
        "--sim-alone",
        action="store_true",
        help="benchmark: step the model with a stand-in PD hold, no IPC (needs --duration)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    _setup_logging()
    p = _parser()
    args = p.parse_args(argv)  # exits 2 on bad arguments
    if args.duration is not None and not 0 < args.duration <= 1e6:
        p.error(f"--duration {args.duration:g}: allowed (0, 1e6] s")
    if args.sim_alone and args.duration is None:
        p.error("--sim-alone needs --duration")
    try:
        setup = load_config(args.config, args.robot)
    except ConfigError as e:
        log.error("%s", e)
        return EXIT_CONFIG
    if args.realtime:
        setup = with_mode(setup, "realtime")
    if args.command_timeout is not None:
        if not 0.001 <= args.command_timeout <= 10.0:
            p.error(f"--command-timeout {args.command_timeout:g}: allowed [0.001, 10] s")
        setup = with_command_timeout(setup, args.command_timeout)

    from .host import ipc

    try:
        prefix = ipc.check_prefix(args.service_prefix)
    except ValueError as e:
        log.error("--service-prefix: %s", e)
        return EXIT_CONFIG

    from .host import loop

    stop = loop.install_stop_handlers()
    realtime = setup.config.pacing.mode == "realtime"

    if args.echo:
        return _echo(prefix, setup, args.duration, stop)

    try:
        from .simulation.plant import Simulation

        sim = Simulation(setup)
    except Exception as e:  # noqa: BLE001 - a model that does not compile is a runtime failure
        log.error("cannot build the model from %s: %s", setup.robot_path, e)
        return EXIT_RUNTIME
    height = setup.robot.height
    mode = "sim-alone" if args.sim_alone else ("realtime" if realtime else "lockstep")
    log.info(
        "model %.1f kg%s, %.2f m (%s); %s; prefix %s; config %s",
        sim.mass,
        f" + {sim.payload_mass:g} kg payload" if sim.payload_mass else "",
        height,
        setup.robot_path,
        mode,
        prefix,
        setup.config_path,
    )

    if args.sim_alone:
        from .bench.modes import run_sim_alone

        out = run_sim_alone(sim, args.duration)
        steps, sim_time = out["steps"], out["steps"] * TIMESTEP
        for key, what in (("physics_wall", "physics only"), ("host_wall", "with sample fill")):
            log.info(
                "sim-alone %s: %d steps, %.3f s simulated in %.3f s wall: real-time factor %.1f "
                "(%.2f µs/step)",
                what,
                steps,
                sim_time,
                out[key],
                sim_time / out[key],
                out[key] / steps * 1e6,
            )
        print(
            json.dumps(
                {
                    "mode": "sim-alone",
                    "steps": steps,
                    "sim_time": sim_time,
                    "physics_wall": out["physics_wall"],
                    "physics_rtf": sim_time / out["physics_wall"],
                    "physics_step_us": out["physics_wall"] / steps * 1e6,
                    "host_wall": out["host_wall"],
                    "host_rtf": sim_time / out["host_wall"],
                    "host_step_us": out["host_wall"] / steps * 1e6,
                }
            )
        )
        return EXIT_OK

    try:
        link = ipc.sim_link(prefix, wake=not realtime)
    except ipc.IpcError as e:
        log.error("%s", e)
        return EXIT_RUNTIME
    viewer = loop.open_viewer(sim) if args.viewer else None
    host = loop.SimHost(
        sim, link, realtime=realtime, duration=args.duration, stop=stop, viewer=viewer
    )
    code = EXIT_OK
    try:
        host.run()
    except loop.NoControllerError as e:
        log.error("%s", e)
        code = EXIT_NO_CONTROLLER
    finally:
        link.close()
        if viewer is not None:
            viewer.close()
    log.info("%s", host.summary())
    n = host.n
    print(
        json.dumps(
            {
                "mode": mode,
                "steps": n.steps,
                "sim_time": n.steps * TIMESTEP,
                "wall": host.wall,
                "rtf": n.steps * TIMESTEP / host.wall if host.wall > 0 else None,
                "holds": n.holds,
                "rejected": n.rejected,
                "stale": n.stale,
                "missed_slots": n.missed_slots,
                "pushes_applied": sim.pushes.applied,
                "physics_us": n.t_physics / n.steps * 1e6 if n.steps else None,
                "host_us": n.t_host / n.steps * 1e6 if n.steps else None,
                "wait_us": n.t_wait / n.steps * 1e6 if n.steps else None,
                "exit_code": code,
            }
        )
    )
    return code


def _echo(prefix: str, setup, duration: float | None, stop) -> int:
    from .bench.modes import run_echo
    from .host import ipc
    from .host.loop import NoControllerError

    try:
        link = ipc.sim_link(prefix)
    except ipc.IpcError as e:
        log.error("%s", e)
        return EXIT_RUNTIME
    max_echoes = None if duration is None else round(duration / TIMESTEP)
    log.info("echo on %s -> %s", link.in_name, link.out_name)
    code = EXIT_OK
    echoes, wall = 0, 0.0
    try:
        echoes, wall = run_echo(
            link,
            max_echoes=max_echoes,
            connect_timeout=setup.config.pacing.connect_timeout,
            stop=stop,
        )
    except NoControllerError as e:
        log.error("%s", e)
        code = EXIT_NO_CONTROLLER
    finally:
        link.close()
    rate = echoes / wall if wall > 0 else float("nan")
    log.info("echo: %d samples in %.3f s (%.0f per s)", echoes, wall, rate)
    print(json.dumps({"mode": "echo", "echoes": echoes, "wall": wall, "exit_code": code}))
    return code


if __name__ == "__main__":
    sys.exit(main())
