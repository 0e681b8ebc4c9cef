"""The flight checks: limits two parameters set together, checked before anything is flown.

Each parameter has its own range (`rollsf_ros.params`); these are the cross-parameter limits
a node would otherwise hit mid-flight, and the warning of a lane that can close no
correction interval. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from rollsf_ros.flight.simulators import gimbal_config
from rollsf_ros.models.bias_calibration import calibration_sigma
from rollsf_ros.models.units import DEG_PER_HOUR
from rollsf_ros.param_spec import ParameterError

if TYPE_CHECKING:
    from rollsf_ros.node_params import GimbalSimulatorParams
    from rollsf_ros.run_config import RunConfig

__all__ = [
    'GIMBAL_STEP_LIMIT',
    'check_flight',
    'check_prelaunch',
    'lowest_imu_rate_hz',
    'period_warning',
]


def check_prelaunch(config: RunConfig) -> None:
    """The pre-launch must be long enough for the bias calibration's stated 1σ.

    Raises:
        ParameterError: One line naming the parameters and the fix.
    """
    imu, gim = config.imu_simulator, config.gimbal_simulator
    if imu.alignment == 'perfect':
        return
    rest = gimbal_config(gim).mems.rest_gyro.at_rest(gim.launch_bias_shift_dph * DEG_PER_HOUR)
    stated = gim.bias_calibration_sigma_dph * DEG_PER_HOUR
    seconds = imu.prelaunch_s
    got = calibration_sigma(rest, seconds)
    if got <= stated:
        return
    longest = 86400.0
    if calibration_sigma(rest, longest) > stated:
        msg = (f'gimbal_simulator.bias_calibration_sigma_dph = {stated / DEG_PER_HOUR:g} °/h is '
               'below what any pre-launch gives this platform gyro '
               f'({calibration_sigma(rest, longest) / DEG_PER_HOUR:.2f} °/h after a day: its '
               'in-run bias and noise); raise it')
        raise ParameterError(msg)
    lo, hi = seconds, longest
    while hi - lo > 0.5:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if calibration_sigma(rest, mid) <= stated else (mid, hi)
    msg = (f'imu_simulator.prelaunch_s = {seconds:g} s is too short for the platform gyro\'s bias '
           f'calibration at rest to reach its stated 1σ (gimbal_simulator.'
           f'bias_calibration_sigma_dph = {stated / DEG_PER_HOUR:g} °/h; {seconds:g} s gives '
           f'{got / DEG_PER_HOUR:.2f} °/h): set prelaunch_s to {math.ceil(hi)} or more')
    raise ParameterError(msg)


GIMBAL_STEP_LIMIT = 0.25
"""Largest Kp/J·h at which the gimbal's explicit rate-loop sub-step is stable: the bound
:class:`rollsf_ros.models.gimbal.Gimbal` enforces (test/test_params.py ties the two)."""


def lowest_imu_rate_hz(gimbal: GimbalSimulatorParams) -> float:
    """The lowest IMU rate the gimbal model can run at, Hz.

    The gimbal steps its rate loop in `substeps` sub-steps of the IMU sample interval (its
    loop is tied to the IMU's clock), so a slow IMU makes the sub-step too long for the
    loop's bandwidth: 75.4 Hz for the nominal 30 Hz loop and 10 sub-steps.
    """
    config = gimbal_config(gimbal)
    return config.rate_gain / config.platform_inertia / (GIMBAL_STEP_LIMIT * config.substeps)


def check_flight(config: RunConfig) -> None:
    """Cross-parameter checks of a live run, before any node is built or anything written.

    Each parameter has its own range (`rollsf_ros.params`); these are the limits that come
    from two parameters together, which a node would otherwise hit mid-flight.

    Raises:
        ParameterError: One line naming the parameters and the fix.
    """
    rate = config.imu_simulator.rate_hz
    try:
        lowest = math.ceil(lowest_imu_rate_hz(config.gimbal_simulator) * 10.0) / 10.0
    except ValueError as err:  # a gimbal no node could build (ground_calibration_s)
        msg = f'gimbal_simulator.{err}'
        raise ParameterError(msg) from err
    if rate < lowest:
        msg = (
            f'imu_simulator.rate_hz = {rate} Hz is below {lowest} Hz, the lowest the gimbal '
            'model runs at (its rate loop steps at the IMU sample interval); '
            f'set imu_simulator.rate_hz to {lowest} or more'
        )
        raise ParameterError(msg)
    check_prelaunch(config)


def period_warning(config: RunConfig, duration_s: float) -> str | None:
    """A one-line warning when a corrected lane can close no correction interval, else None.

    Args:
        config: The run configuration (its lanes and each one's sf_corrector.period_s).
        duration_s: The flight's length, s.
    """
    long = {lane: config.corrector(lane).period_s for lane in config.corrected}
    long = {lane: period for lane, period in long.items() if period > duration_s}
    if not long:
        return None
    values = set(long.values())
    periods = (f'= {values.pop()} s' if len(values) == 1 else
               '(' + ', '.join(f'{lane} {period} s' for lane, period in long.items()) + ')')
    return (
        f'sf_corrector.period_s {periods} is longer than the {duration_s:g} s flight: '
        f'no correction interval closes and the {", ".join(long)} lane(s) stay '
        'uncorrected; lower sf_corrector.period_s or fly longer'
    )
