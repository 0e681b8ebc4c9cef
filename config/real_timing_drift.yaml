# rollsf_ros — config/real_timing.yaml with a free-running gimbal clock 20 ppm fast against the
# IMU's (its stamps drift by 20 µs a second); the Kalman lanes estimate the drift (prior 50 ppm).
# At constant spin a drift is an SF error: the report says so. The rest as real_timing.yaml:
#
# The paper's scenario on real electronics: every sensor on its own rate,
# stamps and losses. Level cruise at 3600 °/s as in flight.yaml; the SINS IMU at 1 kHz is
# the time base; the gimbal board samples its encoder at 2 kHz and its platform gyro at
# 500 Hz, and its stamps are 310 µs late with 20 µs (1σ) of Gaussian jitter. 0.1 % of
# the samples of each stream are lost at random, and a 50 ms burst loses both gimbal
# streams at 22 s and the IMU at 37 s. The corrector's calibrated offset is 260 µs:
# 50 µs off the true 310 µs (the Kalman lanes estimate the rest; a constant offset at
# constant spin merges with the encoder's zero offset). The encoder is read at each IMU
# stamp from a straight line fitted over 5 ms of its readings, which averages the jitter.
imu_simulator:
  ros__parameters:
    profile: level_cruise
    rate_hz: 1000.0
    duration_s: 60.0
    spin_rate_dps: 3600.0
    speed_mps: 250.0
    imu_model: siimu02
    roll_gyro_sf_error_ppm: 600.0
    seed: 1
    output_rate_hz: 100.0
    drop_fraction: 0.001
    burst_start_s: 37.0
    burst_duration_s: 0.05
gimbal_simulator:
  ros__parameters:
    encoder_cpr: 2500
    encoder_error_arcmin: 20.0
    friction_scale: 1.0
    seed: 2
    output_rate_hz: 100.0
    encoder_rate_hz: 2000.0
    gyro_rate_hz: 500.0
    stamp_latency_s: 0.00031
    stamp_jitter_s: 0.00002
    drop_fraction: 0.001
    burst_start_s: 22.0
    burst_duration_s: 0.05
    clock_drift_ppm: 20.0
/**/sf_corrector:
  ros__parameters:
    period_s: 5.0
    gimbal_gyro_range_dps: 300.0
    gimbal_time_offset_s: 0.00026
    gimbal_time_offset_sigma_s: 0.0001
    gimbal_stamp_jitter_s: 0.00002
    encoder_fit_window_s: 0.005
    gimbal_clock_drift_sigma_ppm: 50.0
/**/sins_integrator:
  ros__parameters:
    output_rate_hz: 100.0
    coning: true
    sculling: true
rollsf:
  ros__parameters:
    lanes: [raw, paper, kalman_aided]
