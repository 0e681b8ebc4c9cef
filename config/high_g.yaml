# rollsf_ros — a non-ideal gimbal: bearing friction growing with g-load makes the platform
# lag by ≈10 % of the roll rate at the load peaks and saturates the ±300 °/s MEMS gyro
# (Sandia measured ≈360 °/s at 3600 °/s and 50 g, METHOD.md).
# A spinning shell (3600 °/s) on a ballistic arc, 600 m/s at 50°, with drag; from 20 s to
# 30 s it weaves with a lift of 50 g·sin(2π t / 1 s) normal to the velocity, so the
# bearings carry up to 50 g (a ballistic arc alone is in free fall: 0 g lateral). The dry
# bearing friction is 2.0× nominal and grows 1 %/g: the residual rate peaks at ≈390 °/s.
# On the launcher the gimbal board calibrates its platform gyro's SF for 60 s (body at rest,
# platform swung ±295 °/s against the encoder): ≈1.2 ppm 1σ left, 1.5 ppm assumed by the
# filter (docs/aiding.md, "Ground calibration"). Its launcher is elevated 50°: leveling leaves
# b/(g·cos 50°) = 0.18° of roll (1σ); both gyros' g-sensitivity (1 °/h per g, assumed) acts in
# the weave (docs/models.md, "The pre-launch phase", "g-sensitivity").
#   .venv/bin/rollsf run --config config/high_g.yaml
# Doubles are written with a decimal point (ROS rejects an integer for a double parameter).
imu_simulator:
  ros__parameters:
    profile: ballistic
    rate_hz: 1000.0
    duration_s: 60.0
    spin_rate_dps: 3600.0
    speed_mps: 600.0
    elevation_deg: 50.0
    maneuver_g: 50.0
    maneuver_start_s: 20.0
    maneuver_duration_s: 10.0
    maneuver_period_s: 1.0
    imu_model: siimu02
    roll_gyro_sf_error_ppm: 600.0
    seed: 1
    output_rate_hz: 100.0
gimbal_simulator:
  ros__parameters:
    encoder_cpr: 2500
    encoder_error_arcmin: 20.0
    friction_scale: 2.0
    ground_calibration_s: 60.0
    seed: 2
    output_rate_hz: 100.0
/**/sf_corrector:
  ros__parameters:
    period_s: 5.0
    gimbal_gyro_range_dps: 300.0
    gimbal_sf_error_ppm: 1.5
/**/sins_integrator:
  ros__parameters:
    output_rate_hz: 100.0
    coning: true
    sculling: true
rollsf:
  ros__parameters:
    lanes: [raw, paper, kalman_aided]
