"""The nodes' rate loop (rosimport.spin_at) on a stand-in rospy: when it steps, sleeps and ends."""

from __future__ import annotations

from lieskill.ros.rosimport import spin_at


class _InterruptError(Exception):
    pass


class _BackwardsError(Exception):
    pass


class _Rospy:
    """rospy's Rate / is_shutdown / exceptions, scripted: each sleep does what ``sleeps`` says."""

    ROSInterruptException = _InterruptError
    ROSTimeMovedBackwardsException = _BackwardsError

    def __init__(self, sleeps: list[str], shutdown_after: int = 1000) -> None:
        self.sleeps, self.rates, self.checks, self.shutdown_after = sleeps, [], 0, shutdown_after

    def Rate(self, hz: float) -> _Rospy:
        self.rates.append(hz)
        return self

    def sleep(self) -> None:
        what = self.sleeps.pop(0) if self.sleeps else "ok"
        if what == "interrupt":
            raise _InterruptError
        if what == "backwards":
            raise _BackwardsError

    def is_shutdown(self) -> bool:
        self.checks += 1
        return self.checks > self.shutdown_after


def test_steps_until_ros_shuts_down_at_the_rate_asked() -> None:
    ros, steps = _Rospy([], shutdown_after=3), []
    spin_at(ros, 250.0, lambda: steps.append(1) is None)
    assert len(steps) == 3 and ros.rates == [250.0]


def test_a_step_returning_false_ends_the_loop_before_sleeping() -> None:
    ros, steps = _Rospy(["ok", "interrupt"]), []

    def step() -> bool:
        steps.append(1)
        return len(steps) < 2

    spin_at(ros, 100.0, step)
    assert len(steps) == 2 and ros.sleeps == ["interrupt"]  # the second step ended it: no sleep after


def test_a_clock_moving_backwards_skips_a_sleep_an_interrupt_ends() -> None:
    ros, steps = _Rospy(["ok", "backwards", "ok", "interrupt", "ok"]), []
    spin_at(ros, 100.0, lambda: steps.append(1) is None)
    assert len(steps) == 4 and ros.sleeps == ["ok"]
