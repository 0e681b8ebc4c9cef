"""The parameters of every node (the user contract), one table a node.

The tables here are the one place a parameter is defined: the nodes declare them with a
ROS descriptor built from these specs, `rollsf run --set` validates against them before any
node starts (:mod:`rollsf_ros.run_config`), and the configuration reference
(docs/configuration.md) is generated from them. Nothing here imports rclpy, so the CLI can
check a configuration without ROS.
"""

from __future__ import annotations

from rollsf_ros.node_params import check_records
from rollsf_ros.param_spec import ParamSpec

P = ParamSpec
_SEED = P('seed', 1, 'seed of the random errors drawn for this run', '', 0, 2**31 - 1)
_OUTPUT_RATE = P('output_rate_hz', 100.0, 'rate of the odometry, roll and /clock outputs', 'Hz',
                 1.0, 1000.0)
_TRANSPORT = (
    P('transport_latency_s', 0.0, 'fixed part of the latency from this board to the host '
      '(receive time = send time + latency; 0 with the random part: delivered when sent)',
      's', 0.0, 1.0),
    P('transport_random_s', 0.0, 'mean of the exponential part of that latency', 's',
      0.0, 0.1),
    P('stall_start_s', 0.0, 'start of a stall of the link to the host, from t0 (every message '
      'sent in it arrives at its end, in order)', 's', 0.0, 7200.0),
    P('stall_duration_s', 0.0, 'length of that stall (0: none)', 's', 0.0, 1.0),
)
TRANSPORT_PARAMETERS = tuple(spec.name for spec in _TRANSPORT)
"""A simulator's parameters of its board's link to the host (models.timing.StreamTiming's)."""
_IMU_TIME_BASE = (
    P('imu_time_base', 'fitted', 'the IMU sample interval each /imu/data sample is integrated '
      'over: fitted (a robust line through stamp against sample count over the last '
      'imu_time_base_window_s; host stamps with jitter) or stamps (each sample\'s own stamp '
      'step; hardware stamps at the sample instant)', choices=('fitted', 'stamps')),
    P('imu_time_base_window_s', 60.0, 'span of IMU stamps the sample period is fitted over '
      '(a sliding window, refitted every 256 samples)', 's', 0.1, 1e6),
)
IMU_MOUNTING = P('imu_mounting_rpy_deg', [0.0, 0.0, 0.0], 'rotation body ← IMU as ROS roll, '
                 'pitch, yaw (v_body = Rz(yaw)·Ry(pitch)·Rx(roll)·v_imu), applied to /imu/data '
                 'wherever it is read: graph-wide, in the parameters file\'s /** section', '°',
                 size=3)
_IMU_PERIOD = P('imu_period_s', 0.0, 'fitted time base of an irregular /imu/data (steps not '
                'whole periods): the period every sample counts, known in advance (rollsf '
                'replay: the whole bag\'s fit); 0: fitted from the stamps as they come',
                's', 0.0, 10.0)

IMU_SIMULATOR: tuple[ParamSpec, ...] = (
    P('profile', 'level_cruise', 'flight profile', choices=(
        'spin', 'spin_decay', 'level_cruise', 'spin_cone', 'ballistic')),
    P('rate_hz', 1000.0, 'IMU sample rate (a run needs ≥ 75.4 Hz: the gimbal model steps its '
      'loop at the IMU sample interval)', 'Hz', 50.0, 20000.0),
    P('duration_s', 60.0, 'flight duration', 's', 0.01, 7200.0),
    P('spin_rate_dps', 3600.0, 'roll (spin) rate at the start of the flight', '°/s', 0.0, 20000.0),
    P('spin_rate_end_dps', 1800.0, 'spin rate at the end of the flight (spin_decay)', '°/s',
      0.0, 20000.0),
    P('spin_ramp', 'linear', 'law of the spin from spin_rate_dps to spin_rate_end_dps '
      '(spin_decay; level_cruise when the two differ)', choices=('linear', 'exponential',
                                                                 'hold_ramp')),
    P('spin_hold_s', 0.0, 'hold of the start rate before the ramp (spin_ramp hold_ramp)', 's',
      0.0, 7200.0),
    P('speed_mps', 250.0, 'speed (level_cruise), launch speed (ballistic)', 'm/s', 0.0, 3000.0),
    P('heading_deg', 0.0, 'heading, clockwise from north', '°', -360.0, 360.0),
    P('elevation_deg', 45.0, 'launch elevation (ballistic)', '°', 0.0, 85.0),
    P('maneuver_g', 0.0, 'peak lift of a weave manoeuvre, normal to the velocity (ballistic; '
      '0: none)', 'g', 0.0, 200.0),
    P('maneuver_start_s', 20.0, 'start of the weave (ballistic)', 's', 0.0, 7200.0),
    P('maneuver_duration_s', 10.0, 'length of the weave (ballistic)', 's', 0.0, 7200.0),
    P('maneuver_period_s', 1.0, 'period P of the weave: lift = maneuver_g·sin(2π t/P), '
      'pull-up first (ballistic)', 's', 0.001, 3600.0),
    P('cone_half_angle_deg', 5.0, 'half-angle β of the coning motion (spin_cone)', '°', 0.0, 45.0),
    P('cone_rate_hz', 1.0, 'coning rate (spin_cone)', 'Hz', 0.0, 100.0),
    P('gravity_model', 'wgs84', 'gravity model of truth and strapdown',
      choices=('wgs84', 'constant')),
    P('latitude_deg', 50.45, 'reference latitude of the local ENU frame', '°', -90.0, 90.0),
    P('alignment', 'leveling', 'the SINS\'s initial attitude: perfect (the truth at t0, no '
      'pre-launch), leveling (roll and pitch from the accelerometers at rest, heading from the '
      'launcher\'s azimuth; the platform gyro\'s bias calibrated at rest against the Earth '
      'rate), or two_position (leveling in two positions 180° apart in roll, which cancels the '
      'lateral accelerometer biases)', choices=('perfect', 'leveling', 'two_position')),
    P('prelaunch_s', 120.0, 'time at rest on the launcher before t0 (latitude_deg, azimuth '
      'heading_deg, elevation the flight\'s at t0): leveling and the platform gyro\'s bias '
      'calibration (not with alignment perfect)', 's', 1.0, 86400.0),
    P('launcher_azimuth_sigma_deg', 0.05, '1σ of the launcher\'s surveyed azimuth: the '
      'SINS\'s heading error at t0 (drawn per seed)', '°', 0.0, 10.0),
    P('two_position_index_deg', 0.01, '1σ of the 180° roll turn of a two-position leveling '
      '(the launcher\'s index; half of it is left in roll)', '°', 0.0, 10.0),
    P('imu_model', 'siimu02', 'IMU error model preset', choices=('siimu02', 'perfect')),
    P('roll_gyro_sf_error_ppm', 600.0, 'roll (x) gyro scale-factor error', 'ppm', -1e5, 1e5),
    P('gyro_noise_scale', 1.0, 'simulated gyros\' turn-on bias, bias instability and ARW '
      'relative to the datasheet (the sf_corrector filter assumes its own figures)', '',
      0.0, 100.0),
    P('gyro_g_sensitivity_dph_per_g', 1.0, '1σ of each SINS gyro\'s g-sensitivity to the '
      'axial specific force, drawn per axis (siimu02; no datasheet figure: the stated '
      'assumption)', '°/h/g', 0.0, 1000.0),
    _SEED,
    P('imu_sample_kind', 'average', 'what a /imu/data sample carries: the average rate and '
      'specific force over its sample interval, or their instantaneous (filtered) values at '
      'its stamp', choices=('average', 'instantaneous')),
    P('drop_fraction', 0.0, 'share of /imu/data samples lost at random (the truth keeps '
      'them)', '', 0.0, 0.5),
    P('burst_start_s', 0.0, 'start of a burst of lost /imu/data samples, from t0', 's',
      0.0, 7200.0),
    P('burst_duration_s', 0.0, 'length of that burst (0: none)', 's', 0.0, 60.0),
    *_TRANSPORT,
    _OUTPUT_RATE,
    P('publish_clock', True, 'publish /clock at the output rate (false: another node is the '
      'host\'s clock, the host_link of a graph whose messages reach the host over a link)'),
    P('real_time_factor', 1.0, 'pace of a stand-alone simulator (sim s per wall s)', '',
      0.01, 1000.0),
    P('wait_for_readers', 0, 'stand-alone: start once /imu/data has this many readers', '',
      0, 1000),
    P('start_delay_s', 1.0, 'stand-alone: then wait this long for the rest of the graph', 's',
      0.0, 600.0),
)

GIMBAL_SIMULATOR: tuple[ParamSpec, ...] = (
    P('encoder_cpr', 2500, 'encoder cycles per revolution (×4 decoding)', 'CPR', 1, 1_000_000),
    P('encoder_error_arcmin', 20.0, 'amplitude of the angle-periodic encoder error', 'arcmin',
      0.0, 600.0),
    P('gyro_noise_scale', 1.0, 'simulated platform gyro\'s bias repeatability, bias '
      'instability and ARW relative to the datasheet (the sf_corrector filter assumes its own '
      'figures)', '', 0.0, 100.0),
    P('gyro_sf_error_ppm', 280.0, 'simulated platform gyro SF error 1σ, drawn once per run '
      '(a gyro calibrated before flight: what the calibration leaves)', 'ppm', 0.0, 100000.0),
    P('friction_scale', 1.0, 'bearing friction relative to nominal (larger: platform lags)', '',
      0.0, 10000.0),
    P('g_sensitivity_dph_per_g', 1.0, '1σ of the platform gyro\'s g-sensitivity to the change '
      'of lateral load since t0, drawn per unit (no datasheet figure: the stated assumption)',
      '°/h/g', 0.0, 1000.0),
    P('rate_modulation_dps', 0.0, 'amplitude of a square-wave platform rate setpoint ±a (0: '
      'off, the loop nulls the platform rate); where the motor cannot hold the platform it '
      'still swings between its dragged rate and +a, which lets the filter calibrate the '
      'platform gyro\'s SF', '°/s', 0.0, 299.0),
    P('rate_modulation_period_s', 2.0, 'period of that square wave', 's', 0.001, 3600.0),
    P('ground_calibration_s', 0.0, 'pre-launch calibration of the platform gyro\'s SF: with the '
      'body at rest the motor swings the platform ±295 °/s (2.5 s period) this long and the '
      'board fits the gyro against the encoder; from launch on it reports the reading divided '
      'by 1 + ŝ_g (0: off; else at least 7.5 s; 60 s leaves ≈1.2 ppm 1σ: set '
      'sf_corrector.gimbal_sf_error_ppm to 1.5)', 's', 0.0, 3600.0),
    P('prelaunch_s', 0.0, 'time at rest before launch over which the board calibrates its '
      'gyro\'s bias against the Earth rate (a Kalman filter: the bias at launch, not a window '
      'mean); from launch on it reports the reading less b̂ (0: off; rollsf: '
      'imu_simulator.prelaunch_s unless the alignment is perfect)', 's', 0.0, 86400.0),
    P('launcher_earth_rate_dph', 0.0, 'the Earth rate along the spin axis on the launcher '
      '(rollsf: from imu_simulator.latitude_deg, heading_deg and the launch elevation)', '°/h',
      -15.05, 15.05),
    P('launch_bias_shift_dph', 3.0, '1σ of the platform gyro bias\'s shift at launch (drawn; '
      'what the calibration at rest cannot see)', '°/h', 0.0, 1000.0),
    P('bias_calibration_sigma_dph', 3.0, 'stated 1σ of the bias calibration at rest (the Kalman '
      'lanes\' prior with the launch shift); the pre-launch must be long enough to reach it',
      '°/h', 0.01, 1000.0),
    _SEED,
    _OUTPUT_RATE,
    P('encoder_rate_hz', 0.0, 'encoder sample rate (0: on the IMU samples, same stamps)', 'Hz',
      0.0, 100000.0),
    P('gyro_rate_hz', 0.0, 'platform gyro sample rate, at most the IMU rate (0: on the IMU '
      'samples, same stamps)', 'Hz', 0.0, 20000.0),
    P('stamp_latency_s', 0.0, 'latency of the gimbal board\'s stamps after the true sample '
      'instant', 's', -0.1, 0.1),
    P('stamp_jitter_s', 0.0, '1σ of the Gaussian jitter of each gimbal stamp', 's', 0.0, 0.001),
    P('clock_drift_ppm', 0.0, 'drift of a free-running gimbal clock against the IMU\'s (0: '
      'stamped by the flight computer)', 'ppm', -1000.0, 1000.0),
    P('drop_fraction', 0.0, 'share of each gimbal stream\'s samples lost at random', '',
      0.0, 0.5),
    P('burst_start_s', 0.0, 'start of a burst in which both gimbal streams are lost, from t0',
      's', 0.0, 7200.0),
    P('burst_duration_s', 0.0, 'length of that burst (0: none)', 's', 0.0, 60.0),
    *_TRANSPORT,
)

SF_CORRECTOR: tuple[ParamSpec, ...] = (
    P('period_s', 5.0, 'correction period Δt', 's', 0.01, 3600.0),
    P('aiding_period_s', 0.1, 'correction period of an aided lane (kalman_aided): K, bias and '
      'roll corrections at this period once the filter\'s gates pass (the paper lane keeps '
      'period_s)', 's', 0.002, 3600.0),
    P('max_roll_step_deg', 0.05, 'largest roll correction of an aided lane after its first: '
      'a larger one is spread over the next intervals', '°', 1e-6, 360.0),
    P('method', 'paper', 'estimator: the paper (K = 1 − Δ1), its exact inverse 1/(1 + Δ1), '
      'a Kalman filter over every sample (SF and bias), or that filter also resetting the '
      'lane roll (default: the lane\'s name, when it is one of these)',
      choices=('paper', 'paper_exact', 'kalman', 'kalman_aided')),
    P('gimbal_gyro_range_dps', 300.0, 'range of the platform MEMS gyro (saturation test)', '°/s',
      1.0, 100000.0),
    P('encoder_cpr', 2500, 'encoder resolution the Kalman filter assumes (quantisation noise)',
      'CPR', 1, 1_000_000),
    P('encoder_harmonics', 2, 'harmonics of the encoder error the Kalman filter estimates', '',
      0, 16),
    P('imu_sample_kind', 'average', 'what a /imu/data sample carries: the average rate and '
      'specific force over its sample interval, or their instantaneous (filtered) values at '
      'its stamp', choices=('average', 'instantaneous')),
    *_IMU_TIME_BASE,
    IMU_MOUNTING,
    P('gimbal_joint_name', '', 'the gimbal\'s joint in /gimbal/joint_states, picked by name '
      '(empty: the first joint of each message)'),
    P('gimbal_time_offset_s', 0.0, 'calibrated offset of the gimbal stamps after the IMU\'s '
      '(taken off them; the Kalman lanes\' time-offset prior)', 's', -0.1, 0.1),
    P('gimbal_time_offset_sigma_s', 1e-4, '1σ of that calibration (Kalman lanes: prior of the '
      'time-offset state; 0: not estimated)', 's', 0.0, 0.01),
    P('gimbal_clock_drift_sigma_ppm', 0.0, 'prior 1σ of a gimbal clock drift (Kalman lanes; 0: '
      'not estimated, one clock)', 'ppm', 0.0, 1000.0),
    P('gimbal_clock', 'shared', 'the gimbal board\'s clock: shared with the IMU\'s (hardware '
      'synchronised or PPS-disciplined stamps: no drift assumed), or measured against the '
      'host from each message\'s receive time and the gimbal stamps mapped onto the IMU\'s '
      '(offline chain: rollsf montecarlo)', choices=('shared', 'measured')),
    P('gimbal_stamp_jitter_s', 0.0, '1σ of the gimbal stamp jitter the Kalman filter assumes '
      '(measurement noise ω·σ)', 's', 0.0, 0.001),
    P('encoder_fit_window_s', 0.0, 'window of the straight-line fit that reads the encoder at '
      'an IMU stamp, averaging its stamp jitter (0: the two readings either side)', 's',
      0.0, 0.1),
    # What the Kalman filter assumes of the sensors (datasheet values: RollFilterConfig's
    # defaults), apart from what the simulators draw, so that a mismatch can be flown.
    P('sf_error_ppm', 600.0, 'roll-gyro SF error 1σ the Kalman filter assumes', 'ppm',
      0.0, 100000.0),
    P('bias_dph', 150.0, 'roll-gyro turn-on bias 1σ the Kalman filter assumes', '°/h',
      0.0, 100000.0),
    P('bias_instability_dph', 100.0, 'roll-gyro bias instability (IEEE 952 B) the Kalman '
      'filter assumes', '°/h', 0.0, 100000.0),
    P('angle_random_walk_deg_rt_h', 0.5, 'roll-gyro ARW the Kalman filter assumes', '°/√h',
      1e-6, 1000.0),
    P('gimbal_bias_dph', 10.0, 'platform gyro bias repeatability 1σ the Kalman filter assumes',
      '°/h', 0.0, 100000.0),
    P('gimbal_bias_instability_dph', 7.0, 'platform gyro in-run bias stability the Kalman '
      'filter assumes', '°/h', 0.0, 100000.0),
    P('gimbal_angle_random_walk_deg_rt_h', 0.15, 'platform gyro ARW the Kalman filter assumes',
      '°/√h', 0.0, 1000.0),
    P('gimbal_bias_margin', 2.0, 'factor on both platform gyro bias figures the Kalman filter '
      'assumes: no innovation checks them and the roll\'s 1σ rests on them (2: honest up to '
      '2× the datasheet)', '', 1.0, 100.0),
    P('gimbal_sf_error_ppm', 280.0, 'platform gyro SF error 1σ the Kalman filter assumes',
      'ppm', 0.0, 100000.0),
    P('encoder_error_arcmin', 20.0, 'encoder error amplitude the Kalman filter assumes (prior '
      '1σ of each harmonic)', 'arcmin', 0.0, 600.0),
    P('initial_roll_sigma_deg', 0.0, 'roll 1σ of the SINS\'s alignment at t0 the Kalman filter '
      'carries: common to the SINS and the platform (set from the leveled roll), seen by no '
      'measurement (rollsf: from imu_simulator.alignment; 0: a perfect start)', '°', 0.0, 90.0),
    P('gimbal_bias_calibration_dph', 0.0, 'stated 1σ of the platform gyro bias calibration at '
      'rest the Kalman filter assumes: its bias prior is then this and launch_bias_shift_dph '
      'instead of gimbal_bias_dph (0: not calibrated; rollsf: '
      'gimbal_simulator.bias_calibration_sigma_dph unless the alignment is perfect)', '°/h',
      0.0, 1000.0),
    P('launch_bias_shift_dph', 3.0, '1σ of the platform gyro bias\'s shift at launch the Kalman '
      'filter assumes (with a calibration at rest)', '°/h', 0.0, 1000.0),
    P('nis_gate', 1.5, 'Kalman lanes: mean NIS of an interval above which the filter is '
      'inconsistent: the measurement noise is inflated by that NIS (×100 at most per '
      'interval) from the interval\'s start, which is filtered again, and from then on; said '
      'on /diagnostics (0: never)', '', 0.0, 1000.0),
    P('max_gap_s', 0.1, 'longest gap of a stream that is bridged; an interval with a longer '
      'one is rejected (gap)', 's', 0.001, 10.0),
    P('input_timeout_s', 1.0, 'IMU stamps the gimbal streams may lag before their samples '
      'are given up on (ERROR on /diagnostics)', 's', 0.01, 3600.0),
    P('input_wall_timeout_s', 5.0, 'wall seconds without any input while its writers are '
      'still in the graph after which the corrector says so (ERROR on /diagnostics; 0: '
      'never); keep it above the simulator\'s 3 s wait for its last acknowledgements', 's',
      0.0, 3600.0),
)

SINS_INTEGRATOR: tuple[ParamSpec, ...] = (
    _OUTPUT_RATE,
    P('use_correction', True, 'apply the K published on sf/correction (false: a lane without '
      'correction, the default of a lane named raw)'),
    P('use_bias', False, 'also subtract the roll-gyro bias published on sf/bias (rollsf: set '
      'from the lane\'s method)'),
    P('use_roll_aiding', False, 'also add the roll corrections published on sf/roll_correction '
      '(rollsf: set from the lane\'s method)'),
    P('correction_period_s', 5.0, 'period of the corrector feeding this lane (rollsf: its '
      'sf_corrector.period_s; another value is an error)', 's', 0.01, 3600.0),
    P('imu_sample_kind', 'average', 'what a /imu/data sample carries: the average rate and '
      'specific force over its sample interval, or their instantaneous (filtered) values at '
      'its stamp', choices=('average', 'instantaneous')),
    *_IMU_TIME_BASE,
    _IMU_PERIOD,
    IMU_MOUNTING,
    P('correction_wait_s', 1.0, 'IMU stamps past an interval\'s end after which its K is '
      'overdue: the lane goes on with its last K and says so', 's', 0.0, 3600.0),
    P('input_wall_timeout_s', 5.0, 'wall seconds without /imu/data while its writer is still '
      'in the graph after which the lane says it cannot go on (ERROR on /diagnostics; 0: '
      'never); keep it above the simulator\'s 3 s wait for its last acknowledgements', 's',
      0.0, 3600.0),
    P('coning', True, 'coning compensation in the attitude update'),
    P('sculling', True, 'sculling compensation in the velocity update'),
    P('gravity_model', 'wgs84', 'gravity model', choices=('wgs84', 'constant')),
    P('latitude_deg', 50.45, 'reference latitude of the local ENU frame', '°', -90.0, 90.0),
    P(
        'initial_attitude',
        [1.0, 0.0, 0.0, 0.0],
        'initial quaternion body→ENU [w, x, y, z]',
        size=4,
    ),
    P('initial_velocity', [0.0, 0.0, 0.0], 'initial ENU velocity', 'm/s', size=3),
    P('initial_position', [0.0, 0.0, 0.0], 'initial ENU position', 'm', size=3),
    P('initial_roll', 0.0, 'initial unwrapped roll angle', 'rad', -1e9, 1e9),
    P('initial_time', 0.0, 'time of the initial state (the flight start t0)', 's', 0.0, 1e10),
    P('initial_time_ns', 0, 'the same, exact in ns (overrides initial_time when > 0; for '
      'bags stamped with wall-clock time)', 'ns', 0, 2**62),
)

RECORDER: tuple[ParamSpec, ...] = (
    P('output_dir', '', 'bag folder to create (rosbag2 layout; it must not exist); empty: '
      'bags/<UTC time> (rollsf run: --out)'),
    P('topics', [], 'topics to record; empty: every topic, discovered periodically (rollsf '
      'run: the run\'s topics)'),
    P('compression', 'zstd', 'MCAP chunk compression', choices=('zstd', 'none')),
    P('discovery_period_s', 0.2, 'period of the poll for new publishers (wall clock)', 's',
      0.01, 60.0),
    P('min_free_mib', 1.0, 'stop recording (bag closed, readable) below this free disk space '
      '(0: never)', 'MiB', 0.0, 1e6),
)
"""The recorder's parameters; `output_dir` and `topics` are the run's own in `rollsf run`."""

NODES: dict[str, tuple[ParamSpec, ...]] = {
    'imu_simulator': IMU_SIMULATOR,
    'gimbal_simulator': GIMBAL_SIMULATOR,
    'sf_corrector': SF_CORRECTOR,
    'sins_integrator': SINS_INTEGRATOR,
    'recorder': RECORDER,
}
LANE_NODES = ('sf_corrector', 'sins_integrator')
"""The nodes of a lane: one of each in every lane's namespace, `/<lane>/<node>`."""

check_records(NODES)  # at every import: a parameter added to one and not the other fails here

RUN: tuple[ParamSpec, ...] = (
    P('lanes', ['raw', 'paper'], 'lanes of the run, each a namespace: its method is '
      '/<lane>/sf_corrector.method; a lane named after a method (or raw: no correction) '
      'needs none'),
)
"""The runner's own section, `rollsf:` in a parameters file (no node of that name exists)."""
