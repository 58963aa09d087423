"""The plant simulator: the robot's kinematic model with motor, wheel and encoder non-idealities."""
from omnifleet_core.sim.noise import NoiseProfile, load_noise_profile, noise_profile_names
from omnifleet_core.sim.plant import FleetPlant, Plant

__all__ = ['NoiseProfile', 'load_noise_profile', 'noise_profile_names', 'FleetPlant', 'Plant']
