"""The one execution loop (eq. 3.20/3.21): open loop keeps its plan, reactive steps from the measured one."""

from __future__ import annotations

import numpy as np
import torch

from lieskill.skill.rollout import closed_loop


def _halve(x: np.ndarray, _t: int) -> np.ndarray:
    return 0.5 * x


def _push_at_2(t: int, x: np.ndarray) -> np.ndarray:
    return x + 8.0 if t == 2 else x


def test_open_loop_ignores_the_push_and_reactive_corrects_from_it() -> None:
    x0 = np.array([16.0])
    des, meas = closed_loop(x0, 4, "open_loop", _halve, _push_at_2, np.stack)
    assert des[:, 0].tolist() == [16.0, 8.0, 4.0, 2.0, 1.0]
    assert meas[:, 0].tolist() == [16.0, 8.0, 12.0, 2.0, 1.0]  # the push is measured, not planned from
    des, meas = closed_loop(x0, 4, "reactive", _halve, _push_at_2, np.stack)
    assert des[:, 0].tolist() == [16.0, 8.0, 4.0, 6.0, 3.0]  # planned from the pushed state
    assert meas[:, 0].tolist() == [16.0, 8.0, 12.0, 6.0, 3.0]


def test_zero_steps_and_torch_states() -> None:
    x0 = torch.ones(3, 2)
    des, meas = closed_loop(x0, 0, "reactive", lambda x, _t: 2 * x, lambda _t, x: x, torch.stack)
    assert des.shape == meas.shape == (1, 3, 2) and torch.equal(des[0], x0)
    des, _ = closed_loop(x0, 3, "open_loop", lambda x, _t: 2 * x, lambda _t, x: x, torch.stack)
    assert des.shape == (4, 3, 2) and torch.equal(des[-1], 8 * x0)


def test_each_step_is_told_its_index_from_the_start() -> None:
    seen: list[int] = []

    def step(x: np.ndarray, t: int) -> np.ndarray:
        seen.append(t)
        return x + 1.0

    des, _ = closed_loop(np.zeros(1), 5, "reactive", step, lambda _t, x: x, np.stack)
    assert seen == [0, 1, 2, 3, 4] and des[-1, 0] == 5.0
