"""The graph's nodes as separate processes (what `ros2 launch` starts), on one domain."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from typing import TYPE_CHECKING

import numpy as np
import rclpy
from nav_msgs.msg import Odometry
from rclpy.experimental import EventsExecutor
from rosbags.highlevel import AnyReader

from rollsf_ros import qos
from rollsf_ros.bag import read_bag
from rollsf_ros.graph import flight_nodes, parameters_file
from rollsf_ros.run_config import load_config
from rollsf_ros.topics import run_topics

if TYPE_CHECKING:
    from pathlib import Path

    from rclpy.context import Context

DURATION_S = 2.0


def test_separate_processes_record_the_same_topics(tmp_path: Path, ros_context: Context) -> None:
    # Two lanes: this is about the process mechanics; each more lane is two more processes
    # on what may be a loaded 2-core machine.
    config = load_config(
        sets=[f'imu_simulator.duration_s={DURATION_S}', 'rollsf.lanes=[raw, paper]',
              # time for the recorder to discover every topic before the flight starts
              'imu_simulator.start_delay_s=3.0'])
    bag = tmp_path / 'bag'
    specs = flight_nodes(config, bag)
    params = tmp_path / 'params.yaml'
    params.write_text(parameters_file(specs))
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    # A watcher in this process counts each lane's outputs (subscribed before they start).
    watcher = rclpy.create_node('watcher', context=ros_context)
    # It may match a lane late and miss its first outputs: it waits for the last stamp.
    seen = {f'/{lane}/sins/odom': -1 for lane in config.lanes}
    for topic in seen:
        watcher.create_subscription(Odometry, topic, lambda m, t=topic: seen.__setitem__(
            t, m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), qos.SENSOR_STREAM)
    executor = EventsExecutor(context=ros_context)
    executor.add_node(watcher)
    procs: dict[str, subprocess.Popen[str]] = {}
    # Readers first, the simulator last (it waits for its readers anyway).
    for spec in [*specs[1:], specs[0]]:
        cmd = [sys.executable, '-m', f'rollsf_ros.nodes.{spec.executable}', '--ros-args',
               '-r', f'__node:={spec.name}', '-r', f'__ns:={spec.namespace}',
               '--params-file', str(params)]
        procs[spec.fqn] = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                           stderr=subprocess.STDOUT, text=True)
    simulator = procs['/imu_simulator']
    last_ns = round(DURATION_S * 1e9)
    try:
        # The simulator exits by itself once its readers acknowledged the last sample; the
        # lanes may still be working through their queues (a loaded machine): wait, bounded,
        # until every lane's last output is out, as a user would before stopping the graph.
        assert simulator.wait(timeout=60) == 0, simulator.stdout.read() if simulator.stdout else ''
        deadline = time.monotonic() + 60.0
        while min(seen.values()) < last_ns and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        time.sleep(0.5)  # and reach the recorder's bag
    finally:
        executor.shutdown()
        watcher.destroy_node()
        for proc in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        outputs = {}
        for name, proc in procs.items():
            try:
                outputs[name] = proc.communicate(timeout=30)[0]
            except subprocess.TimeoutExpired:  # never leave a node behind
                proc.kill()
                outputs[name] = f'did not stop on SIGINT: {proc.communicate()[0]}'
    hung = [name for name, out in outputs.items() if out.startswith('did not stop')]
    assert not hung, {name: outputs[name][-2000:] for name in hung}
    for name, proc in procs.items():
        assert proc.returncode == 0, f'{name}: {outputs[name][-2000:]}'
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert types == run_topics(config.lanes)
    samples = round(DURATION_S * 1000)
    assert counts['/imu/data'] == samples
    assert counts['/truth/imu'] == samples + 1
    # The simulator waits for every reader of its own streams, so those are complete. A
    # lane's outputs are recorded from the moment the recorder discovers them (as with
    # `ros2 bag record`; on a loaded machine that can be after the lane's first outputs):
    # from then on, none may be missing, up to the last one.
    data = read_bag(bag, [f'/{lane}/sins/odom' for lane in config.lanes])
    for lane in config.lanes:
        stamps = data[f'/{lane}/sins/odom']['stamp_ns']
        assert 0 < len(stamps) <= samples // 10, lane
        assert stamps[-1] == round(DURATION_S * 1e9), lane
        assert set(np.diff(stamps).tolist()) <= {10_000_000}, lane
