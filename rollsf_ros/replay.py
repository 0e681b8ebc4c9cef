"""The mechanism of `rollsf replay`: what a recorded flight offers the estimator side.

:func:`inspect_flight` checks a bag and finds its start and initial state; the command
(:func:`rollsf_ros.commands.run_replay`) builds the graph of :func:`rollsf_ros.graph.replay_nodes`
from it. The player publishes the bag's sensor streams with their original stamps; the lanes
(sf_corrector + sins_integrator) and a recorder run with it in one process, and the new
bag has the layout of a live run, with the report beside it. Everything downstream computes
from stamps (the n-th K applies to the samples stamped in (t_n, t_{n+1}]; the corrector
aligns the streams by their stamps), so replaying a bag of `rollsf run` with the same parameters
reproduces every K of the live run and the lanes' roll to rounding.

The integrators start from the bag's first `/truth/odom` (a simulated flight: the perfect
transfer alignment of the live run) or else from the configuration
(`sins_integrator.initial_*`); a flight aligned on its launcher (imu_simulator's alignment
status on `/diagnostics`) starts them from its aligned state instead, and the correctors
take the pre-launch's priors (the alignment's roll 1σ, the platform gyro's bias
calibration) from the same statuses; their initial time t0 is one IMU sample interval before the
first IMU sample (the SINS's stamps are the time base; the gimbal's may be late or early).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag import (
    BagDamagedError,
    BagError,
    jazzy_typestore,
    read_bag,
    read_raw,
    stream_raw,
)
from rollsf_ros.estimation.timebase import fit_period
from rollsf_ros.flight.prelaunch import aligned_state_of
from rollsf_ros.models.rotation import quat_rotate, quat_to_rpy
from rollsf_ros.topics import (
    COMMON_TOPICS,
    ESTIMATOR_INPUTS,
    SENSOR_TOPICS,
    Flight,
    check_types,
    imu_remap_hint,
    usable_stamps,
)

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

INITIAL_STATE_TOPICS = ('/truth/odom', '/truth/roll')


def inspect_flight(bag: Path, *, allow_partial: bool = False,
                   remap: dict[str, str] | None = None, gimbal: bool = True,
                   joint_name: str = '') -> Flight:
    """Check that a bag can be replayed and find its start and initial state.

    Args:
        bag: The bag (a rosbag2 folder, or a .mcap, .db3 or ROS 1 .bag file).
        allow_partial: Use the readable part of a damaged bag.
        remap: Recorded topic -> contract topic, for a bag with topic names of its own
            (``ros2 bag play --remap``).
        gimbal: Some lane corrects its SF and needs the gimbal's streams; without, only
            `/imu/data` is needed (a raw lane alone).
        joint_name: The gimbal's joint in `/gimbal/joint_states` (`gimbal_joint_name`;
            empty: the first), which the bag's first message must have.

    Returns:
        The flight.

    Raises:
        BagError: Unreadable bag (:class:`BagDamagedError` when damaged and not
            ``allow_partial``), a needed topic missing or of another type, a needed
            stream without two increasing stamps, or no gimbal reading.
    """
    partial, damage = False, ''
    try:
        types = _types(bag, allow_partial=False, remap=remap)
    except BagDamagedError as err:
        if not allow_partial:
            raise
        types, partial, damage = _types(bag, allow_partial=True, remap=remap), True, str(err)
    check_types(types, bag)
    inputs = [t for t in ESTIMATOR_INPUTS if gimbal or t == '/imu/data']
    missing = [t for t in inputs if t not in types]
    if missing:
        msg = (
            f'{bag}: the estimator needs {", ".join(missing)}, which the bag does not have '
            f'(it has: {", ".join(sorted(types)) or "no topics"})' + imu_remap_hint(types)
            + ('' if '/imu/data' in missing else '; `--lanes raw` replays the IMU alone')
        )
        raise BagError(msg)
    # every topic the player plays: what it will skip (allow_partial) is said before; the
    # simulators' pre-launch (the lanes' start) from /diagnostics
    wanted = list(dict.fromkeys(t for t in [*inputs, *INITIAL_STATE_TOPICS, *SENSOR_TOPICS,
                                            '/diagnostics'] if t in types))
    data = read_bag(bag, wanted, allow_partial=allow_partial, remap=remap, keep=_stamps_only,
                    keep_message=_prelaunch_only, spill=True)
    data, _ = usable_stamps(data, bag)  # what the lanes will drop: not the flight's start
    if empty := next((t for t in ('/imu/data', *inputs) if not len(data[t])), None):
        msg = f'{bag}: no message on {empty}: nothing to replay'
        raise BagError(msg)
    if gimbal and joint_name:
        check_joint(bag, joint_name, remap)
    encoder_ns = data['/gimbal/joint_states']['stamp_ns'] if gimbal else None
    imu_ns = data['/imu/data']['stamp_ns']
    t0_ns = flight_start_ns(imu_ns, encoder_ns)
    state: dict[str, Any] = {'initial_time': t0_ns * 1e-9, 'initial_time_ns': t0_ns}
    if len(imu_ns) >= 2 and not (fit := fit_period(imu_ns)).regular:
        state['imu_period_s'] = fit.period_ns * 1e-9  # no period to follow: the bag's mean
    odom = data.get('/truth/odom')
    if odom is not None and len(odom):
        state.update(_truth_state(odom, data.get('/truth/roll')))
    state.update(_prelaunch_state(data.get('/diagnostics'), bag))
    topics = {t: ty for t, ty in types.items() if t in SENSOR_TOPICS}
    counts = {t: len(data[t]) for t in inputs}
    t_end_ns = max(int(data[t]['stamp_ns'][-1]) for t in inputs if len(data[t]))
    return Flight(
        bag=bag, topics=topics, t0_ns=t0_ns, initial_state=state, partial=partial,
        counts=counts, t_end_ns=t_end_ns, damage=damage, remap=dict(remap or {}),
        skipped={t: dict(data[t].skipped) for t in wanted if data[t].skipped},
        allow_partial=allow_partial,
    )


def check_joint(bag: Path, name: str, remap: dict[str, str] | None) -> None:
    """The gimbal's joint must be in the first `/gimbal/joint_states` message.

    Raises:
        BagError: It is not, naming the joints there are and the parameter.
    """
    stream = stream_raw(bag, ['/gimbal/joint_states'], remap=remap, allow_partial=True)
    data = next((m[2] for m in stream.messages()), None)  # the first chunk is read, no more
    msg: Any = (None if data is None else
                jazzy_typestore().deserialize_cdr(data, 'sensor_msgs/msg/JointState'))
    first = [] if msg is None else list(msg.name)
    if name not in first:
        msg = (f'{bag}: /gimbal/joint_states has no joint {name!r} (its first message has: '
               f'{", ".join(first) or "no joint"}): set sf_corrector.gimbal_joint_name to '
               'one of them')
        raise BagError(msg)


def flight_start_ns(imu_ns: Any, encoder_ns: Any) -> int:
    """t0: one IMU sample period before the first IMU sample (the SINS is the time base).

    The IMU's first sample measures the interval that starts at t0; the gimbal's stamps,
    on their own board, may be late or early and do not set it. A bag with a single IMU
    sample falls back on the first encoder stamp.
    """
    if len(imu_ns) >= 2:
        return int(imu_ns[0]) - round(fit_period(imu_ns).period_ns)
    return int(imu_ns[0] if encoder_ns is None else encoder_ns[0])


STAMPS_ONLY = ('sensor_msgs/msg/Imu', 'sensor_msgs/msg/JointState')
"""The 1 kHz streams, of which :func:`inspect_flight` needs only the stamps."""


def _stamps_only(msgtype: str, arrays: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
    """What :func:`inspect_flight` holds of a topic: a 1 kHz stream's stamps, else all.

    The flight's start, end, period and counts are the streams' stamps; the initial state
    is the first `/truth/odom` and `/truth/roll` (100 Hz), and the pre-launch statuses.
    """
    return {'stamp_ns': arrays['stamp_ns']} if msgtype in STAMPS_ONLY else arrays


def _types(bag: Path, *, allow_partial: bool, remap: dict[str, str] | None) -> dict[str, str]:
    """Topic -> type of every topic of a bag (a complete bag: no message is read)."""
    return read_raw(bag, [], allow_partial=allow_partial, remap=remap).available


PRELAUNCH_NODES = ('/imu_simulator', '/gimbal_simulator')
"""The nodes whose `/diagnostics` statuses say the flight's pre-launch state."""

_NO_STATUS: dict[str, Any] = {'status': ()}


def _prelaunch_only(msgtype: str, message: dict[str, Any]) -> Any:
    """What :func:`inspect_flight` holds of a message read as dicts (``keep_message``).

    Of a DiagnosticArray its pre-launch statuses (``PRELAUNCH_NODES``), each as its name
    and its key-values as strings (a repeated key: its last value); an hour's other
    statuses (36 000 interval verdicts) are not held. Any other type as read.
    """
    if msgtype != COMMON_TOPICS['/diagnostics']:
        return message
    said = [{'name': status.get('name'),
             'values': {str(kv.get('key')): str(kv.get('value', ''))
                        for kv in status.get('values', [])}}
            for status in message.get('status', []) if status.get('name') in PRELAUNCH_NODES]
    return {'status': said} if said else _NO_STATUS


def _prelaunch_state(diag: Any, bag: Path) -> dict[str, Any]:
    """The aligned initial state and the pre-launch priors the simulators said, if any."""
    out: dict[str, Any] = {}
    for msg in diag.messages if diag is not None else ():
        for status in msg.get('status', []):
            values = status['values']
            try:
                if status.get('name') == '/imu_simulator' and 'alignment' in values:
                    out.update(aligned_state_of(values))
                elif status.get('name') == '/gimbal_simulator' and (
                        'bias_calibration_stated_dph' in values):
                    out['gimbal_bias_calibration_dph'] = float(
                        values['bias_calibration_stated_dph'])
            except (KeyError, ValueError) as err:
                msg_ = f'{bag}: a pre-launch status on /diagnostics is malformed ({err})'
                raise BagError(msg_) from err
    return out


def _truth_state(odom: Any, roll: Any) -> dict[str, Any]:
    """Initial state from the first truth odometry: pose, ENU velocity, unwrapped roll."""
    q = np.asarray(odom['orientation'][0], dtype=np.float64)  # [w, x, y, z]
    q = q / np.linalg.norm(q)
    # Odometry twist is in the body (child) frame: rotate it into ENU.
    vel_n = quat_rotate(q, np.asarray(odom['linear_velocity'][0], dtype=np.float64))
    first_roll = float(roll['data'][0]) if roll is not None and len(roll) else math.nan
    euler_roll = float(quat_to_rpy(q)[0])
    # /truth/roll is the unwrapped roll the live run started from; it agrees with the
    # orientation's Euler roll modulo whole turns.
    initial_roll = first_roll if math.isfinite(first_roll) else euler_roll
    return {
        'initial_attitude': [float(v) for v in q],
        'initial_velocity': [float(v) for v in vel_n],
        'initial_position': [float(v) for v in odom['position'][0]],
        'initial_roll': initial_roll,
    }


__all__ = ['INITIAL_STATE_TOPICS', 'check_joint', 'inspect_flight']
