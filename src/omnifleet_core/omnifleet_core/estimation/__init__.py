"""Localization (pure Python): measurements, the floor fiducial map, the fusing filter."""
from omnifleet_core.estimation.ekf import (LocalizationConfig, LocalizationFilter, LocalizationStats,
                                           config_for_profile)
from omnifleet_core.estimation.fiducials import FiducialGrid
from omnifleet_core.estimation.measurements import (EncoderSample, FiducialSighting, GyroSample,
                                                    Measurement)

__all__ = ['LocalizationConfig', 'LocalizationFilter', 'LocalizationStats', 'config_for_profile',
           'FiducialGrid', 'EncoderSample', 'FiducialSighting', 'GyroSample', 'Measurement']
