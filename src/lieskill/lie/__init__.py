"""lieskill.lie."""
