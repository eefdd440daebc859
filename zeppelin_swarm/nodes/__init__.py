"""Thin nodes: read cached inputs, call a core stepper, publish."""
