"""A stand-in for Quanser's ``quanser`` package, for tests (see hardware.py)."""
