"""A stand-in controller in Python: answers each sensor sample with a PD hold command.

For tests and benchmarks of the sim host without the Rust controller. It speaks the same
lockstep protocol: for every new sensor sample (by seq) it publishes one CommandSample with
that seq. ``python -m sim_host.bench.standin --service-prefix P [--duration S]`` runs it until the
given simulated time has been answered.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
import time
from collections.abc import Sequence

from .. import wire
from ..host import ipc

NEVER = 2**64 - 1


class StandIn:
    """One controller link with a preset command; :meth:`poll` answers new samples."""

    def __init__(
        self,
        prefix: str,
        q: Sequence[float] = (0.0,) * wire.JOINT_COUNT,
        kp: float = 3000.0,
        kd: float = 60.0,
        mode: int = wire.CommandMode.HOLD,
        node_name: str = "standin_controller",
    ) -> None:
        self.link = ipc.controller_link(prefix, node_name)
        self.sample = wire.SensorSample()
        self.sample_addr = ctypes.addressof(self.sample)
        self.command = wire.CommandSample()
        self.command_addr = ctypes.addressof(self.command)
        c = self.command
        c.mode = mode
        c.schema_version = wire.SCHEMA_VERSION
        for i in range(wire.JOINT_COUNT):
            c.q_des[i] = q[i]
            c.kp[i] = kp
            c.kd[i] = kd
        self.last_seq = NEVER
        self.samples = 0
        self.answered = 0

    def poll(self, answer: bool = True) -> bool:
        """Read every waiting sample; answer the newest if it is new. True if one was new."""
        new = False
        while self.link.receive_into(self.sample_addr):
            self.samples += 1
            if self.sample.seq != self.last_seq:
                new = True
                self.last_seq = self.sample.seq
        if new and answer:
            self.send(self.last_seq)
        return new

    def send(self, seq: int) -> None:
        """Publish the preset command with the given seq."""
        self.command.seq = seq
        self.link.publish(self.command_addr)
        self.answered += 1

    def close(self) -> None:
        self.link.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim_host.bench.standin", description=__doc__)
    p.add_argument("--service-prefix", default="dmpwalk")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds to answer")
    p.add_argument("--kp", type=float, default=3000.0)
    p.add_argument("--kd", type=float, default=60.0)
    p.add_argument("--timeout", type=float, default=30.0, help="wall seconds to wait for data")
    args = p.parse_args(argv)
    s = StandIn(args.service_prefix, kp=args.kp, kd=args.kd)
    last_seq = round(args.duration * 1000)
    t0 = time.perf_counter()
    t_last = t0
    try:
        while s.last_seq == NEVER or s.last_seq < last_seq:
            if s.poll():
                t_last = time.perf_counter()
                continue
            idle = time.perf_counter() - t_last
            if idle > args.timeout:
                print("standin: no sensor sample; giving up", file=sys.stderr)
                return 3
            if idle > 100e-6:
                time.sleep(50e-6)
    finally:
        s.close()
    print(
        f"standin: answered {s.answered} samples in {time.perf_counter() - t0:.3f} s",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
