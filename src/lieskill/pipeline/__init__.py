"""lieskill.pipeline."""
