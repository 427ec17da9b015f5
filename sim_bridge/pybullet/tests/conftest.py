"""Shared fixtures: the repo's parameters and the fixture house, and a quiet pybullet."""

import json
from pathlib import Path

import pytest

from cmar_pybullet.__main__ import load_params
from cmar_pybullet.scene import Episode

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def params():
    return load_params(REPO / "config" / "cmar.toml")


@pytest.fixture(scope="session")
def house():
    return json.loads((REPO / "config" / "scenes" / "fixture_house.json").read_text())


def episode(house, x, y, yaw, target="toothbrush"):
    return Episode({"scene": house, "start": {"x": x, "y": y, "yaw": yaw}, "target": target, "seed": 0, "task": "ios"})
