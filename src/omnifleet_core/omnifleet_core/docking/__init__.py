"""Docking (pure Python): geometry, the relative-pose sensor, soft alignment, the latch, the retry
sequence, the coupled pair's kinematics and its gyro heading. See each module's docstring."""
from omnifleet_core.docking.alignment import AlignerConfig, FineAligner, RelativePoseFilter
from omnifleet_core.docking.bump import Bump, BumpConfig, BumpDetector
from omnifleet_core.docking.coupled import (CoupledBody, LatchedMemberWheels, PairOdometry,
                                           dead_zone_inverse, member_twist)
from omnifleet_core.docking.gyro import GyroBias, GyroConfig, Standstill
from omnifleet_core.docking.geometry import DockErrors, DockGeometry, DockMode, dock_mode
from omnifleet_core.docking.latch import CaptureEnvelope, ContactRecord, LatchEvent, SimulatedLatch
from omnifleet_core.docking.sensor import (RelativePoseReading, RelativePoseSensor,
                                           RelativePoseSensorConfig)
from omnifleet_core.docking.sequence import (DockError, DockingSequence, DockState, SequenceConfig,
                                             SequenceStatus)

__all__ = ['AlignerConfig', 'Bump', 'BumpConfig', 'BumpDetector', 'FineAligner', 'RelativePoseFilter', 'CoupledBody', 'LatchedMemberWheels',
           'PairOdometry',
           'dead_zone_inverse', 'GyroBias', 'GyroConfig', 'Standstill', 'member_twist', 'DockErrors', 'DockGeometry', 'DockMode', 'dock_mode',
           'CaptureEnvelope', 'ContactRecord', 'LatchEvent', 'SimulatedLatch', 'RelativePoseReading',
           'RelativePoseSensor', 'RelativePoseSensorConfig', 'DockError', 'DockingSequence',
           'DockState', 'SequenceConfig', 'SequenceStatus']
