"""Missions: scenarios (world + barrels + coverage), fleet split, hotspots, tractor plan."""
