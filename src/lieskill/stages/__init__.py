"""lieskill.stages."""
