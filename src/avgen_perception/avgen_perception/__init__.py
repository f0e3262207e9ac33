"""Perception of AV-GeN."""
