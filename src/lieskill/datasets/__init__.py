"""lieskill.datasets."""
