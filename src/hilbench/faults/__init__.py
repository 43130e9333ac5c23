"""Fault injection on every channel the DUT sees."""
