"""The sim host's iceoryx2 ports: a publisher and a subscriber of fixed-size wire samples.

Both services are opened with ``open_or_create`` and exactly the settings of
``wire.ServiceConfig`` (history 0), which the Rust side uses too, so whichever side starts first
creates them. The node does not install iceoryx2's signal handling (the sim host handles SIGTERM
and SIGINT itself) and removes the resources of dead nodes on start, so a peer killed with
SIGKILL never blocks the next start.

The per-sample path is kept small: publishing is a loan, one memmove from a preallocated ctypes
struct and a send; receiving copies the payload out into a preallocated struct and releases the
sample at once.
"""

from __future__ import annotations

import ctypes
import logging
import re
from typing import Any

import iceoryx2 as iox2

from .. import wire

log = logging.getLogger("sim_host")

SENSOR_SERVICE = "sensor"
COMMAND_SERVICE = "command"
DEFAULT_PREFIX = "dmpwalk"
MAX_PREFIX_LEN = 64
_PREFIX_RE = re.compile(r"^[A-Za-z0-9._-]{1,64}$")


class IpcError(Exception):
    """The IPC could not be set up (the sim host exits with code 1)."""


def check_prefix(prefix: str) -> str:
    """The prefix, if it is 1–64 characters of [A-Za-z0-9._-] (the Rust side's rule)."""
    if not _PREFIX_RE.match(prefix):
        raise ValueError(
            f"service prefix {prefix!r}: need 1-{MAX_PREFIX_LEN} characters of "
            "ASCII letters, digits, '-', '_', '.'"
        )
    return prefix


_PEER_PAYLOAD_RE = re.compile(
    r"payload: TypeDetail \{\s*variant: \w+,\s*type_name: StaticString<\d+> "
    r'\{ len: \d+, data: "([^"]*)" \},\s*size: (\d+),\s*alignment: (\d+)'
)


def _peer_payload(name: str) -> str | None:
    """The payload type of an existing service as 'name (size B, align A)', or None."""
    try:
        details = iox2.Service.details(
            iox2.ServiceName.new(name),
            iox2.config.global_config(),
            iox2.MessagingPattern.PublishSubscribe,
            iox2.ServiceType.Ipc,
        )
    except Exception:  # noqa: BLE001 - best effort, only for the error message
        return None
    m = _PEER_PAYLOAD_RE.search(str(details))  # its Debug text is the only way to the types
    if m is None:
        return None
    return f"{m.group(1)} ({m.group(2)} bytes, align {m.group(3)})"


def create_node(name: str) -> Any:
    """An iceoryx2 node without signal handling, after removing the resources of dead nodes."""
    # iceoryx2's own log (stderr) is kept to errors unless IOX2_LOG_LEVEL says otherwise: its
    # notices ("No config file was loaded ...") would drown the sim host's log lines.
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    dead = _count_dead_nodes()
    try:
        node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(name))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
    except Exception as e:  # noqa: BLE001 - any failure here is fatal and reported as such
        raise IpcError(f"cannot create the iceoryx2 node {name!r}: {e!r}") from e
    # Creating a node already removes what dead nodes left behind (iceoryx2's default
    # cleanup_dead_nodes_on_creation); this call makes it explicit and reports failures.
    try:
        state = node.try_cleanup_dead_nodes()
        if state.failed_cleanups:
            log.warning(
                "%d dead iceoryx2 node(s) could not be cleaned up (another user's?)",
                state.failed_cleanups,
            )
    except Exception as e:  # noqa: BLE001 - cleanup is best effort; open reports what matters
        log.warning("dead-node cleanup failed: %r", e)
    if dead:
        left = _count_dead_nodes()
        log.info(
            "found %d dead iceoryx2 node(s) (a process killed without cleanup); removed %d",
            dead,
            dead - left,
        )
    return node


def _count_dead_nodes() -> int:
    try:
        states = iox2.Node.list(iox2.ServiceType.Ipc, iox2.config.global_config())
    except Exception:  # noqa: BLE001 - only for the log line
        return 0
    return sum(1 for st in states if isinstance(st, iox2.NodeState.Dead))


def open_service(node: Any, name: str, payload: type[ctypes.Structure]) -> Any:
    """Open or create a publish-subscribe service with the shared settings of ServiceConfig."""
    cfg = wire.ServiceConfig
    try:
        return (
            node.service_builder(iox2.ServiceName.new(name))
            .publish_subscribe(payload)
            .max_publishers(cfg.MAX_PUBLISHERS)
            .max_subscribers(cfg.MAX_SUBSCRIBERS)
            .subscriber_max_buffer_size(cfg.SUBSCRIBER_BUFFER_SIZE)
            .max_nodes(cfg.MAX_NODES)
            .history_size(0)
            .open_or_create()
        )
    except iox2.PublishSubscribeOpenOrCreateError as e:
        ours = (
            f"{payload.type_name()} ({ctypes.sizeof(payload)} bytes, "
            f"align {ctypes.alignment(payload)})"
        )
        if "IncompatibleTypes" in str(e):
            peer = _peer_payload(name)
            theirs = peer if peer is not None else "a different type"
            raise IpcError(
                f"service {name!r}: wire schema mismatch: ours is {ours}, the peer's is "
                f"{theirs}; rebuild both sides from the same ipc_schema"
            ) from e
        raise IpcError(f"cannot open service {name!r} for {ours}: {e}") from e


def open_event(node: Any, name: str) -> Any:
    """Open or create the event service beside the sample stream ``name`` (the same name)."""
    try:
        return node.service_builder(iox2.ServiceName.new(name)).event().open_or_create()
    except Exception as e:  # noqa: BLE001
        raise IpcError(f"cannot open event service {name!r}: {e!r}") from e


class Link:
    """One node with a publisher of ``out_type`` and a subscriber of ``in_type``.

    The sim host publishes sensor samples and subscribes to commands; a stand-in controller
    does the reverse.

    With ``wake`` (lockstep), each stream also has an event service under its own name (the
    controller's ``LockstepWake``): :meth:`publish` notifies the peer, and :meth:`wait` blocks
    in the kernel until the peer's notification instead of polling, so the two processes of a
    lockstep run take turns on one core.
    """

    def __init__(
        self,
        prefix: str,
        node_name: str,
        out_service: str,
        out_type: type[ctypes.Structure],
        in_service: str,
        in_type: type[ctypes.Structure],
        wake: bool = False,
    ) -> None:
        check_prefix(prefix)
        self.out_name = f"{prefix}/{out_service}"
        self.in_name = f"{prefix}/{in_service}"
        self.node = create_node(node_name)
        self._out_svc = open_service(self.node, self.out_name, out_type)
        self._in_svc = open_service(self.node, self.in_name, in_type)
        try:
            self.publisher = self._out_svc.publisher_builder().create()
            self.subscriber = self._in_svc.subscriber_builder().create()
        except Exception as e:  # noqa: BLE001
            raise IpcError(f"cannot create the ports on {prefix}/*: {e!r}") from e
        self._out_size = ctypes.sizeof(out_type)
        self._in_size = ctypes.sizeof(in_type)
        # Bound methods, looked up once: the hot path does no attribute searches. The public
        # `loan_uninit` is a Python wrapper that re-derives the payload kind on every call
        # (~0.7 µs); for a fixed-size payload it only forwards to the binding's own
        # `__loan_uninit`, which is used directly when it is there (iceoryx2 0.10).
        self._loan = getattr(self.publisher, "__loan_uninit", self.publisher.loan_uninit)
        self._receive = self.subscriber.receive
        self._memmove = ctypes.memmove
        self._notify: Any = None
        self._listener: Any = None
        self._in_event: Any = None
        self._out_event: Any = None
        if wake:
            self._out_event = open_event(self.node, self.out_name)
            self._in_event = open_event(self.node, self.in_name)
            try:
                self._notifier = self._out_event.notifier_builder().create()
                self._listener = self._in_event.listener_builder().create()
            except Exception as e:  # noqa: BLE001
                raise IpcError(f"cannot create the wake-up ports on {prefix}/*: {e!r}") from e
            self._notify = self._notifier.notify

    def publish(self, addr: int) -> None:
        """Send the struct at ``addr`` (``ctypes.addressof`` of an out_type instance)."""
        s = self._loan()
        self._memmove(s.payload_ptr, addr, self._out_size)
        s.assume_init().send()
        if self._notify is not None:
            self._notify()

    def peer_notifies(self) -> bool:
        """Whether the peer sends wake-ups on the incoming stream (a notifier is attached)."""
        return self._in_event is not None and self._in_event.dynamic_config.number_of_notifiers > 0

    def wait(self, timeout: float) -> bool:
        """Block until the peer's wake-up (or one already queued) or ``timeout`` seconds (the
        kernel may round it up to a few ms); True if woken. Only with ``wake``."""
        us = max(1, round(timeout * 1e6))
        return bool(self._listener.timed_wait(iox2.Duration.from_micros(us)))

    def receive_into(self, addr: int) -> bool:
        """Copy the next received sample into the struct at ``addr``; False if none is waiting."""
        s = self._receive()
        if s is None:
            return False
        self._memmove(addr, s.payload_ptr, self._in_size)
        s.delete()
        return True

    def close(self) -> None:
        """Release the ports and the node (their shared-memory resources go with them)."""
        for attr in ("_listener", "_notifier", "subscriber", "publisher"):
            port = self.__dict__.pop(attr, None)
            if port is not None:
                port.delete()
        self._loan = self._receive = self._notify = None  # type: ignore[assignment]
        self._out_svc = self._in_svc = self._in_event = self._out_event = None
        self.node = None

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def sim_link(prefix: str, wake: bool = False) -> Link:
    """The sim host's side: publishes SensorSample, receives CommandSample (``wake``: with the
    lockstep wake-ups, see :class:`Link`)."""
    return Link(
        prefix,
        "sim_host",
        SENSOR_SERVICE,
        wire.SensorSample,
        COMMAND_SERVICE,
        wire.CommandSample,
        wake=wake,
    )


def controller_link(prefix: str, node_name: str = "standin_controller", wake: bool = False) -> Link:
    """A controller's side (for stand-ins and tests): publishes commands, receives samples."""
    return Link(
        prefix,
        node_name,
        COMMAND_SERVICE,
        wire.CommandSample,
        SENSOR_SERVICE,
        wire.SensorSample,
        wake=wake,
    )
