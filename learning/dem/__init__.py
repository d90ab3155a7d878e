"""A particle-simulation (DEM) reference for the RFT simulator, on LIGGGHTS: beds of grains described
by measurable properties (`grains`), intruders on prescribed paths (`geometry`), the decks LIGGGHTS
runs (`deck`, `runner`, `simulation`), the bed's state (`bed`), and the canonical experiments beside
the project's RFT along the same path (`plates`, `strokes`, `reference`), a compliant fin among them:
the fin's mesh bent by the simulator's own fin model, coupled to the DEM stretch by stretch
(`compliant`)."""
from learning.dem.runner import DemError

__all__ = ["DemError"]
