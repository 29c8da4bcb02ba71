"""`lieskill` commands of the artifact area (registered on the root app)."""

from __future__ import annotations

from lieskill.cli.app import app

__all__ = ["app"]
