"""Formation planning (Section 4): navigation function, primitives, PSO, IRIS, formations. Pure."""
