"""The paper's mathematics (Sections 2-3, models (18)-(20)): pure numpy/scipy, no middleware."""
