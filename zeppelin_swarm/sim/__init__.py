"""In-process simulators that run the same core and planning objects as the nodes, and plots."""
