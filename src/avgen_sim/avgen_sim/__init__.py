"""Simulator core of AV-GeN."""
