"""Measured flight data shipped with bayeslat (package data, found through importlib.resources)."""
