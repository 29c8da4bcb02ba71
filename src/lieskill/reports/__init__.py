"""lieskill.reports."""
