"""PyBullet, imported on first use: the rest of lieskill works without it.

``pip install 'lieskill[sim]'`` installs it (PyBullet 3.2.7 ships a Python 3.11 wheel);
without it every simulation entry point raises one :class:`~lieskill.errors.SimError`
line saying so.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from collections.abc import Iterator
from types import ModuleType

from lieskill.errors import SimError

__all__ = ["INSTALL_HINT", "available", "bullet", "bullet_data", "version"]

INSTALL_HINT = (
    "the simulator needs PyBullet, which is not installed: pip install 'lieskill[sim]' "
    "(or: pip install pybullet==3.2.7; `make install` does it)"
)


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence the C library's own lines on stderr (PyBullet prints its build time on import)."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # a captured stream without a descriptor
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _import() -> ModuleType:
    mod = sys.modules.get("pybullet")
    if mod is not None:
        return mod
    with _quiet_stderr():
        return importlib.import_module("pybullet")


def available() -> bool:
    """Whether PyBullet can be imported."""
    try:
        _import()
    except ImportError:
        return False
    return True


def bullet() -> ModuleType:
    """The ``pybullet`` module.

    Raises:
        SimError: PyBullet is not installed (the message says how to install it).
    """
    try:
        return _import()
    except ImportError:
        raise SimError(INSTALL_HINT) from None


def bullet_data() -> str:
    """The folder of ``pybullet_data`` (the Franka Panda URDF and its meshes)."""
    try:
        mod = importlib.import_module("pybullet_data")
    except ImportError:
        raise SimError(INSTALL_HINT) from None
    return str(mod.getDataPath())


def version() -> str:
    """PyBullet's version (the API version number it reports, and the package's when known)."""
    try:
        from importlib.metadata import version as pkg_version

        return pkg_version("pybullet")
    except Exception:  # no distribution metadata: report the API version
        return str(bullet().getAPIVersion())
