"""Fixtures of the simulator tests: PyBullet (skip without it) and short-trained example skills."""

from __future__ import annotations

import pytest

pybullet = pytest.importorskip("pybullet", reason="the simulator tests need lieskill[sim] (pybullet)")
