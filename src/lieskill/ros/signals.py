"""SIGINT / SIGTERM for the skill node: the handler only sets a flag, the control loop stops.

rospy's own handler runs the node's shutdown hooks inside the signal handler, in the
main thread, wherever that thread was interrupted. The skill node's hook must take
the node's lock (it sends the zero twist), and the main thread holds that lock for
most of each control period: a signal landing then deadlocked the node, which went
on running with its connections closed until it was killed (seen under
``roslaunch``). So the node starts rospy with ``disable_signals=True`` and installs
:class:`StopSignals`: its handler takes no lock and does no I/O; the control loop
sees the flag within one period, stops the skill (a zero twist, ``~status``
``aborted`` with the reason) and only then shuts rospy down.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Any

__all__ = ["StopSignals"]


class StopSignals:
    """Turn SIGINT and SIGTERM into a flag (install from the main thread).

    Attributes:
        event: set when a signal arrived.
        name: the signal's name (``SIGINT``) once one arrived, else ``""``.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.event = threading.Event()
        self.name = ""
        self._previous: dict[int, Any] = {}

    def install(self) -> StopSignals:
        """Install the handlers (remembering the previous ones); returns ``self``."""
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        """Put the previous handlers back."""
        for sig, old in self._previous.items():
            signal.signal(sig, old)
        self._previous.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        # no lock, no I/O: the interrupted main thread may hold any lock
        self.name = self.name or signal.Signals(signum).name
        self.event.set()

    @property
    def requested(self) -> bool:
        """Whether a stop signal arrived."""
        return self.event.is_set()
