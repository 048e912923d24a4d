"""Routing: the A* kernel, cost schemes, local replanning and the coverage planner.

Import from the submodules (``from vinescout.planning.astar import astar``); the package
itself stays light so that ``vinescout --help`` does not compile anything.
"""
