"""lieskill.schemas."""
