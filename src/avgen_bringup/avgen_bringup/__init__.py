"""Bringup of AV-GeN."""
