"""The error hierarchy of lieskill.

Every error a user can cause derives from :class:`LieskillError`. Messages name
the bad value (file, topic, row, key) and the fix; the CLI prints them as one
line, without a traceback, and exits with the class's ``exit_code``.
"""

from __future__ import annotations


class LieskillError(Exception):
    """Base class of every error lieskill reports to a user."""

    exit_code: int = 1


class ConfigError(LieskillError):
    """A configuration key or value is invalid (names the key path and allowed values)."""

    exit_code = 2


class InputError(LieskillError):
    """An input file is missing, unreadable, of an unknown format or malformed."""

    exit_code = 3


class IngestError(InputError):
    """A demonstration source cannot be turned into demonstrations."""


class DataError(LieskillError):
    """Demonstration data is numerically invalid (NaN, non-unit quaternions, time going back)."""

    exit_code = 4


class ModelError(LieskillError):
    """A model is misconfigured or was asked something outside its domain."""

    exit_code = 5


class TrainingError(LieskillError):
    """Training could not start or produced no usable model."""

    exit_code = 6


class PipelineError(LieskillError):
    """The stage graph, its cache or its lock file is inconsistent."""

    exit_code = 7


class ArtifactError(LieskillError):
    """A skill artifact is malformed, tampered with, truncated or of a foreign schema."""

    exit_code = 8


class VerificationError(LieskillError):
    """A re-run did not reproduce the recorded artifact."""

    exit_code = 1


class StorageError(LieskillError):
    """The file system refused a write or a read: read-only, full, no permission, a symlink loop.

    Exit code 74 (``EX_IOERR`` of sysexits.h): not bad input, not a bug; the
    message names the path and what to do, and nothing was half-written.
    """

    exit_code = 74


class WorkspaceBusyError(LieskillError):
    """Another lieskill process holds the workspace lock (exit 75, ``EX_TEMPFAIL``: try again later)."""

    exit_code = 75


class SimError(LieskillError):
    """A simulation cannot run (exit 9): no PyBullet, a motion out of reach, a scene that does not fit.

    The message says what to change (install ``lieskill[sim]``, move the base, pick another scene).
    """

    exit_code = 9


class RosError(LieskillError):
    """ROS 1 is not installed for this Python, or no ROS master answers (exit 9)."""

    exit_code = 9
