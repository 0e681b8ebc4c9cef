"""The wall-time watch of a node's inputs (nodes/base.py InputWatch) in the corrector and
the integrator: one ERROR once every input is silent while a writer is still there, none
once the writers left (an orderly end) or before anything came. The clock is injected
(`check(now=...)`): nothing here waits for the timeout."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import Imu

from rollsf_ros import qos
from rollsf_ros.nodes.sf_corrector import SfCorrector
from rollsf_ros.nodes.sins_integrator import SinsIntegrator

if TYPE_CHECKING:
    from conftest import Bench

LATER_S = 3600.0
"""An injected 'now' far beyond any timeout."""


def _imu(k: int) -> Imu:
    msg = Imu()
    msg.header.stamp = Time(sec=0, nanosec=k * 1_000_000)
    msg.angular_velocity.x = 60.0
    msg.linear_acceleration.z = 9.8
    return msg


def _errors(diags: list[DiagnosticArray]) -> list[str]:
    return [s.message for d in diags for s in d.status if s.level == DiagnosticStatus.ERROR]


@pytest.mark.parametrize(('cls', 'params'), [
    (SfCorrector, {}),
    (SinsIntegrator, {'use_correction': False}),
])
def test_silent_inputs_are_one_error_naming_the_streams(
    bench: Bench, cls: Any, params: dict[str, Any],
) -> None:
    node = bench.add(cls, **params)
    diags = bench.collect(DiagnosticArray, '/diagnostics', qos.RESULT)
    pub = bench.publisher(Imu, '/imu/data', qos.SENSOR_STREAM)
    bench.wait_matched()
    assert not node.watch.check(now=time.monotonic() + LATER_S)  # nothing came yet
    bench.feed([lambda k=k: pub.publish(_imu(k)) for k in range(1, 6)], node, ['/imu/data'])
    assert not node.watch.check()  # just arrived
    assert node.watch.check(now=time.monotonic() + LATER_S)
    assert not node.watch.check(now=time.monotonic() + 2 * LATER_S)  # once
    assert bench.spin_until(lambda: len(_errors(diags)) == 1)
    (text,) = _errors(diags)
    assert '/imu/data last stamp 0.005 s, silent' in text
    if cls is SfCorrector:
        assert '/gimbal/imu nothing received' in text
    else:
        assert 'this lane has no more output' in text


def test_writers_that_left_are_an_orderly_end(bench: Bench) -> None:
    node = bench.add(SinsIntegrator, use_correction=False)
    pub = bench.publisher(Imu, '/imu/data', qos.SENSOR_STREAM)
    bench.wait_matched()
    bench.feed([lambda k=k: pub.publish(_imu(k)) for k in range(1, 6)], node, ['/imu/data'])
    bench.node.destroy_publisher(pub)
    assert bench.spin_until(lambda: node.count_publishers('/imu/data') == 0)
    assert not node.watch.check(now=time.monotonic() + LATER_S)


def test_a_finished_node_says_nothing(bench: Bench) -> None:
    node = bench.add(SinsIntegrator, use_correction=False)
    pub = bench.publisher(Imu, '/imu/data', qos.SENSOR_STREAM)
    bench.wait_matched()
    bench.feed([lambda k=k: pub.publish(_imu(k)) for k in range(1, 6)], node, ['/imu/data'])
    node.finish()
    assert not node.watch.check(now=time.monotonic() + LATER_S)


def test_a_zero_timeout_never_says(bench: Bench) -> None:
    node = bench.add(SinsIntegrator, use_correction=False, input_wall_timeout_s=0.0)
    pub = bench.publisher(Imu, '/imu/data', qos.SENSOR_STREAM)
    bench.wait_matched()
    bench.feed([lambda k=k: pub.publish(_imu(k)) for k in range(1, 6)], node, ['/imu/data'])
    assert not node.watch.check(now=time.monotonic() + LATER_S)
