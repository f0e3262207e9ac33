"""Policies of AV-GeN."""
