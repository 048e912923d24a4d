"""Experiments of the paper as library code: pure functions that return plain data, and
the functions that draw their figures (the CLI only wires them to files)."""
