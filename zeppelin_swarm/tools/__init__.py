"""Tools on top of the layers: what orchestrates or reads flights (command-line wrappers)."""
