"""Analysis: figures (and, later, statistics)."""
