"""Terrain following from a DEM: reading it (`dem`), the altitude profile (`follow`) and the
height above the ground along what is flown (`imaging`)."""

from missions.terrain.dem import TERRAIN_EXTRA, Dem, Ground, TerrainError
from missions.terrain.follow import Profile, Terrain, follow

__all__ = ["TERRAIN_EXTRA", "Dem", "Ground", "Profile", "Terrain", "TerrainError", "follow"]
