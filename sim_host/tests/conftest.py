"""Shared fixtures: repository paths, temporary configs, unique iceoryx2 service prefixes."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest
from helpers import REPO, ROBOT


@pytest.fixture
def write_config(tmp_path: Path):
    """Write a sim config into tmp_path; `robot` points at the repository's robot.toml."""

    def write(body: str = "", name: str = "sim.toml", robot: Path | None = ROBOT) -> Path:
        head = f'robot = "{robot}"\n' if robot is not None else ""
        p = tmp_path / name
        p.write_text(head + body)
        return p

    return write


@pytest.fixture
def prefix(request: pytest.FixtureRequest):
    """A service prefix of this test alone; after the test, its services must be gone."""
    import iceoryx2 as iox2

    p = f"test-{os.getpid()}-{uuid.uuid4().hex[:10]}"
    yield p
    left = []
    for svc in ("sensor", "command"):
        name = iox2.ServiceName.new(f"{p}/{svc}")
        # The sample streams and their lockstep wake-ups (event services of the same names).
        for pattern in (iox2.MessagingPattern.PublishSubscribe, iox2.MessagingPattern.Event):
            if iox2.Service.does_exist(
                name, iox2.config.global_config(), pattern, iox2.ServiceType.Ipc
            ):
                left.append(f"{p}/{svc} ({pattern})")
    assert not left, f"iceoryx2 services left behind: {left}"


@pytest.fixture
def env():
    """The environment for sim host subprocesses (unbuffered, package importable)."""
    e = dict(os.environ)
    e["PYTHONUNBUFFERED"] = "1"
    e["PYTHONPATH"] = str(REPO / "sim_host" / "src") + os.pathsep + e.get("PYTHONPATH", "")
    return e
