"""lieskill.skill."""
