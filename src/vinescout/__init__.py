"""vinescout: ground-aerial pest control in vineyards.

Nano-drones comb the rows, avoid unexpected obstacles with onboard A*, spot the pest
beetle Popillia japonica, and hand the hotspots to one slow ground vehicle.
"""

from vinescout.provenance import package_version

__version__ = package_version()
