"""Planner of AV-GeN."""
