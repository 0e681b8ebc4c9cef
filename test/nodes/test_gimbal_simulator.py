"""gimbal_simulator alone: fed /truth/imu, it publishes the platform's sensor readings."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.flight.simulators import gimbal_config
from rollsf_ros.models.gimbal import simulate_gimbal
from rollsf_ros.models.units import ARCMIN, DEG
from rollsf_ros.node_params import GimbalSimulatorParams
from rollsf_ros.nodes.base import stamp_ns
from rollsf_ros.nodes.gimbal_simulator import GimbalSimulator
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import GIMBAL_SIMULATOR
from rollsf_ros.topics import diagnostic_values

if TYPE_CHECKING:
    from conftest import Bench

DT_NS = 1_000_000  # 1 kHz
N = 500  # 0.5 s: 180 turns of the body under the platform
SPIN = 3600.0 * DEG
G = 9.81
OUTPUT_RATE_HZ = 100.0
PARAMS: dict[str, Any] = {'seed': 5, 'output_rate_hz': OUTPUT_RATE_HZ, 'use_sim_time': True}


def truth_imu(k: int) -> Imu:
    """The body's true motion at t = k·dt: constant spin about x, 1 g across the spin axis
    (turning with the body, as gravity does in level flight)."""
    t = k * DT_NS * 1e-9
    msg = Imu()
    msg.header.stamp = Time(sec=(k * DT_NS) // 1_000_000_000, nanosec=(k * DT_NS) % 1_000_000_000)
    msg.header.frame_id = 'base_link'
    msg.angular_velocity.x = SPIN
    msg.linear_acceleration.y = G * math.sin(SPIN * t)
    msg.linear_acceleration.z = G * math.cos(SPIN * t)
    return msg


def run(
    bench: Bench, msgs: list[Imu], **params: Any
) -> tuple[GimbalSimulator, dict[str, list[Any]]]:
    node: GimbalSimulator = bench.add(GimbalSimulator, **{**PARAMS, **params})
    pub = bench.publisher(Imu, '/truth/imu', qos.SENSOR_STREAM)
    got = {
        '/gimbal/joint_states': bench.collect(
            JointState, '/gimbal/joint_states', qos.SENSOR_STREAM
        ),
        '/gimbal/imu': bench.collect(Imu, '/gimbal/imu', qos.SENSOR_STREAM),
        '/gimbal/encoder_angle': bench.collect(
            Float64, '/gimbal/encoder_angle', qos.SENSOR_STREAM
        ),
        '/gimbal/residual_rate': bench.collect(
            Float64, '/gimbal/residual_rate', qos.SENSOR_STREAM
        ),
    }
    bench.wait_matched()
    bench.feed([lambda m=m: pub.publish(m) for m in msgs], node, ['/truth/imu'])
    assert bench.spin_until(lambda: all(len(got[t]) == node.published[t] for t in got))
    return node, got


def model(msgs: list[Imu], seed: int) -> Any:
    """The gimbal model on the same inputs, as the offline chain runs it."""
    rate = np.array([m.angular_velocity.x for m in msgs])
    lateral = np.array(
        [math.hypot(m.linear_acceleration.y, m.linear_acceleration.z) for m in msgs]
    )
    config = gimbal_config(
        GimbalSimulatorParams.of({s.name: s.default for s in GIMBAL_SIMULATOR} | {'seed': seed}))
    return simulate_gimbal(rate, lateral, DT_NS * 1e-9, config, np.random.default_rng(seed))


@pytest.fixture
def flight(bench: Bench) -> tuple[GimbalSimulator, list[Imu], dict[str, list[Any]]]:
    msgs = [truth_imu(k) for k in range(N + 1)]
    node, got = run(bench, msgs)
    return node, msgs, got


def test_one_reading_per_true_sample_stamped_like_it(
    flight: tuple[GimbalSimulator, list[Imu], dict[str, list[Any]]],
) -> None:
    node, msgs, got = flight
    stamps = [stamp_ns(m.header.stamp) for m in msgs]
    joints, imu = got['/gimbal/joint_states'], got['/gimbal/imu']
    assert [stamp_ns(m.header.stamp) for m in joints] == stamps  # the first at t0
    assert [stamp_ns(m.header.stamp) for m in imu] == stamps
    assert {tuple(m.name) for m in joints} == {('platform_roll',)}
    assert {len(m.position) for m in joints} == {1}
    assert {m.header.frame_id for m in imu} == {'gimbal_platform'}
    assert {m.orientation_covariance[0] for m in imu} == {-1.0}
    assert node.received['/truth/imu'] == N + 1
    outputs = N // 10 + 1  # every 10th sample at 100 Hz, from t0
    assert dict(node.published) == {
        '/gimbal/joint_states': N + 1,
        '/gimbal/imu': N + 1,
        '/gimbal/encoder_angle': outputs,
        '/gimbal/residual_rate': outputs,
    }
    assert {t: len(m) for t, m in got.items()} == dict(node.published)
    assert not node.rejected


def test_readings_are_the_model_on_the_same_inputs(
    flight: tuple[GimbalSimulator, list[Imu], dict[str, list[Any]]],
) -> None:
    _, msgs, got = flight
    out = model(msgs, PARAMS['seed'])
    encoder = np.array([m.position[0] for m in got['/gimbal/joint_states']])
    residual = np.array([m.angular_velocity.x for m in got['/gimbal/imu']])
    # a thin wrapper: the same numbers, bit for bit
    assert np.array_equal(encoder, out.encoder_angle)
    assert np.array_equal(residual, out.residual_rate)
    assert [m.data for m in got['/gimbal/encoder_angle']] == encoder[::10].tolist()
    assert [m.data for m in got['/gimbal/residual_rate']] == residual[::10].tolist()


def test_the_platform_is_roll_isolated(
    flight: tuple[GimbalSimulator, list[Imu], dict[str, list[Any]]],
) -> None:
    _, msgs, got = flight
    t = np.array([stamp_ns(m.header.stamp) for m in msgs]) * 1e-9
    encoder = np.array([m.position[0] for m in got['/gimbal/joint_states']])
    residual = np.array([m.angular_velocity.x for m in got['/gimbal/imu']])
    # The platform stays still while the body turns under it: the encoder reads minus the
    # body's swept roll angle (rad), within the encoder's ±20′ periodic error, one count
    # (360°/10000 = 2.16′) and 0.5′ of platform motion.
    assert np.abs(encoder + SPIN * t).max() < (20.0 + 2.16 + 0.5) * ARCMIN
    # The platform gyro reads the residual (rad/s), not the spin: under 1 °/s, 0.03 % of
    # 3600 °/s (its noise and bias, with the loop holding the friction torque)
    assert np.abs(residual).max() < 1.0 * DEG
    assert residual[0] == 0.0  # t0: the empty interval


def test_a_stamp_going_backwards_is_skipped(bench: Bench) -> None:
    msgs = [truth_imu(k) for k in range(101)]
    replayed = [*msgs[:51], truth_imu(40), *msgs[51:]]
    node, got = run(bench, replayed)
    assert node.rejected['stamp_backwards'] == 1
    assert [stamp_ns(m.header.stamp) for m in got['/gimbal/joint_states']] == [
        stamp_ns(m.header.stamp) for m in msgs
    ]
    out = model(msgs, PARAMS['seed'])
    assert np.array_equal([m.position[0] for m in got['/gimbal/joint_states']], out.encoder_angle)


@pytest.mark.parametrize(
    ('params', 'text'),
    [
        (
            {'encoder_cpr': 0},
            'gimbal_simulator.encoder_cpr must be in [1, 1000000] CPR, got 0',
        ),
        (
            {'encoder_cpr': 2500.0},
            'gimbal_simulator.encoder_cpr: expected an integer, got 2500.0; allowed: 1 … 1000000',
        ),
        (
            {'friction_scale': -1.0},
            'gimbal_simulator.friction_scale must be in [0, 10000], got -1.0',
        ),
        (
            {'encoder_error_arcmin': math.nan},
            'gimbal_simulator.encoder_error_arcmin must be a finite number in [0, 600] '
            'arcmin, got nan',
        ),
        (
            {'output_rate_hz': math.inf},
            'gimbal_simulator.output_rate_hz must be a finite number in [1, 1000] Hz, got inf',
        ),
    ],
)
def test_bad_parameters_are_rejected_by_name(
    bench: Bench, params: dict[str, Any], text: str
) -> None:
    with pytest.raises(ParameterError) as err:
        bench.add(GimbalSimulator, **params)
    assert text in str(err.value)
    assert '\n' not in str(err.value)


def test_a_ground_calibration_is_said_once_on_diagnostics(bench: Bench) -> None:
    # the board's pre-launch SF calibration, as the model makes it, in the record
    diag = bench.collect(DiagnosticArray, '/diagnostics', qos.RESULT)
    node, got = run(bench, [truth_imu(k) for k in range(50)], ground_calibration_s=10.0)
    assert bench.spin_until(lambda: len(diag) == node.published['/diagnostics'] == 1)
    cal = node.gimbal.ground_calibration if node.gimbal is not None else None
    assert cal is not None
    (status,) = diag[0].status
    values = diagnostic_values((v.key, v.value) for v in status.values)
    assert values == {'ground_calibration_s': 10.0, 'ground_sf_error': cal.sf_error,
                      'ground_sf_sigma': cal.sigma, 'ground_periods': cal.periods}
    assert status.level == DiagnosticStatus.OK
    assert 'platform gyro SF calibrated at rest before launch (10 s' in status.message
    # the readings are divided by 1 + ŝ_g: without it they differ
    _, raw = run(bench, [truth_imu(k) for k in range(50)])
    assert [m.angular_velocity.x for m in got['/gimbal/imu']] != [
        m.angular_velocity.x for m in raw['/gimbal/imu']]
