"""lieskill.runtime."""
