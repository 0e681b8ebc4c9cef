# rollsf_ros — the embedded default flight: the paper's scenario.
# Level cruise spinning at 3600 °/s (10 Hz), SIIMU02 IMU with a 600 ppm roll-gyro
# scale-factor error, GYPRO4300 platform gyro, 2500 CPR encoder with a ±20′ periodic error,
# correction period Δt = 5 s, 60 s flight, 1 kHz IMU, 100 Hz outputs.
# From the launcher on: 120 s at rest at 50.45° N (imu_simulator.alignment: leveling), the
# SINS leveled on its own accelerometers (0.115° roll 1σ), its heading from the launcher's
# azimuth (0.05° 1σ), the platform gyro's bias calibrated at rest against the Earth rate
# (3 °/h stated 1σ, and a 3 °/h shift at launch); `alignment: perfect` is the truth at t0
# (the flights before the pre-launch, bit for bit). docs/models.md, "The pre-launch phase".
# A ROS 2 parameters file: `ros2 run rollsf_ros <node> --ros-args --params-file` reads it as
# it is; `/**/` matches the per-lane nodes in every namespace. Doubles are written with a
# decimal point (ROS rejects an integer for a double parameter).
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
gimbal_simulator:
  ros__parameters:
    encoder_cpr: 2500
    encoder_error_arcmin: 20.0
    friction_scale: 1.0
    seed: 2
    output_rate_hz: 100.0
/**/sf_corrector:
  ros__parameters:
    period_s: 5.0
    gimbal_gyro_range_dps: 300.0
/**/sins_integrator:
  ros__parameters:
    output_rate_hz: 100.0
    coning: true
    sculling: true
# The runner's own section (no node has this name): the lanes, side by side on the same
# IMU samples. A lane is a namespace; named after a sf_corrector method it uses that method:
# `paper` (the paper's eq. 1-3), `kalman_aided` (a Kalman filter over every sample that
# removes SF error and bias and resets the roll from the gimbal; `kalman`: the same without
# the reset); `raw` has no correction. Any other name sets its method in its own section,
# e.g. a lane `paper_1s` under `/paper_1s/sf_corrector` (method: paper, period_s: 1.0).
rollsf:
  ros__parameters:
    lanes: [raw, paper, kalman_aided]
