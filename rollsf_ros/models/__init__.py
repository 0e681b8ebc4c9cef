"""Physics models: profiles, sensors, gimbal, strapdown, the error budget; numpy, no ROS.

Conventions (REP-103): SI units, body frame FLU (x forward = roll axis), navigation frame
ENU, quaternions scalar first ``[w, x, y, z]`` rotating body vectors into ENU. Rate sensors
output the *average* rate over the sample interval ``(t[k-1], t[k]]``, stamped at its end,
so that ``rate[k] * dt`` is the sensor's angle (or velocity) increment.
"""
