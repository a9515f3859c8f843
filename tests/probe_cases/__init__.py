"""Probe cases by area (see tests/probe.py)."""
