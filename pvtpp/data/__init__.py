"""Sequence data sets (benchmark readers and synthetic generators)."""
