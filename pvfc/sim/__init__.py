"""Closed-loop simulation: plant (2), sensor, sampled-data and continuous-time loops."""

from pvfc.sim.loop import SimulationConfig, compute_metrics, simulate
from pvfc.sim.plant import Plant
from pvfc.sim.plant_base import PlantBase
from pvfc.sim.plants import make_plant
from pvfc.sim.sensor import Encoder

__all__ = ["Encoder", "Plant", "PlantBase", "SimulationConfig", "compute_metrics", "make_plant",
           "simulate"]
