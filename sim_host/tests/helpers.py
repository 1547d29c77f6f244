"""Paths shared by the tests (a plain module: pytest puts tests/ on sys.path)."""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROBOT = REPO / "configs" / "robot.toml"
SIM_CONFIGS = REPO / "configs" / "sim"
PYTHON = sys.executable
