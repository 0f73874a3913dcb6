"""Baselines the paper compares against (DESIGN §4)."""
