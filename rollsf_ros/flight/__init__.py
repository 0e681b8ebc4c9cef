"""A flight from its node parameters: the models the nodes build, its checks and the chain offline.

The modules, one idea each: :mod:`.simulators` (the flight profile, IMU, gimbal and their
streams' timing of imu_simulator's and gimbal_simulator's parameters), :mod:`.lane` (a
lane's aligner, estimator and strapdown of sf_corrector's and sins_integrator's),
:mod:`.vehicle` (the flight and its IMU generated in windows), :mod:`.prelaunch` (the
launcher, the alignment at t0, the platform gyro's bias calibration, the aided floor they
set), :mod:`.checks` (the cross-parameter limits checked before a flight) and
:mod:`.offline` (the whole chain on arrays, equal to the graph bit for bit). Nothing here
imports rclpy.
"""

from __future__ import annotations

__all__: list[str] = []
