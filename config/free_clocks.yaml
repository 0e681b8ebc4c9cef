# rollsf_ros — config/real_timing.yaml with free-running clocks and a link to the host. The
# gimbal board's clock runs free, 20 ppm fast against the IMU's (at constant spin a drift is an
# SF error: 20 ppm of it, and r·t·ω of roll); every message reaches the host after a transport
# latency: the IMU's 0.2 ms plus an exponential part of mean 0.1 ms, the gimbal board's 0.4 ms
# plus 0.2 ms, and the gimbal's link stalls for 30 ms at 41 s (what was sent in it arrives at
# its end, in order). The lanes measure each board's clock against the host's receive times
# (gimbal_clock: measured): the Kalman lanes take the gimbal's rate against the IMU's as
# measurements of their drift state (prior 50 ppm), the paper lane maps the gimbal stamps
# through it; the drift no longer reads as an SF error. The graph gains a host_link node that
# delivers each message at its receive time and steps /clock to it (docs/timing.md,
# "Free-running clocks"); the offline chain (rollsf montecarlo) models the same receive times.
#
# The rest as real_timing.yaml: every sensor on its own rate, stamps and losses. Level cruise
# at 3600 °/s as in flight.yaml; the SINS IMU at 1 kHz is the time base; the gimbal board
# samples its encoder at 2 kHz and its platform gyro at 500 Hz, and its stamps are 310 µs late
# with 20 µs (1σ) of Gaussian jitter. 0.1 % of the samples of each stream are lost at random,
# and a 50 ms burst loses both gimbal streams at 22 s and the IMU at 37 s. The corrector's
# calibrated offset is 260 µs: 50 µs off the true 310 µs (the Kalman lanes estimate the rest).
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
    transport_latency_s: 0.0002
    transport_random_s: 0.0001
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
    transport_latency_s: 0.0004
    transport_random_s: 0.0002
    stall_start_s: 41.0
    stall_duration_s: 0.03
/**/sf_corrector:
  ros__parameters:
    period_s: 5.0
    gimbal_gyro_range_dps: 300.0
    gimbal_time_offset_s: 0.00026
    gimbal_time_offset_sigma_s: 0.0001
    gimbal_stamp_jitter_s: 0.00002
    encoder_fit_window_s: 0.005
    gimbal_clock: measured
    gimbal_clock_drift_sigma_ppm: 50.0
/**/sins_integrator:
  ros__parameters:
    output_rate_hz: 100.0
    coning: true
    sculling: true
rollsf:
  ros__parameters:
    lanes: [raw, paper, kalman_aided]
