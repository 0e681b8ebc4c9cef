"""The one range rule (models.checks): what it accepts, and the one message shape."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollsf_ros.models.checks import RangeError, check_integer, check_range, interval


@pytest.mark.parametrize(
    ('value', 'kwargs', 'text'),
    [
        (-1.0, {}, 'duration_s must be in [0, 7200] s, got -1.0'),
        (0.0, {'lo_open': True}, 'duration_s must be in (0, 7200] s, got 0.0'),
        (7200.0, {'hi_open': True}, 'duration_s must be in [0, 7200) s, got 7200.0'),
        (math.nan, {}, 'duration_s must be a finite number in [0, 7200] s, got nan'),
        ('abc', {}, "duration_s must be a finite number in [0, 7200] s, got 'abc'"),
        (True, {}, 'duration_s must be a finite number in [0, 7200] s, got True'),
        (None, {}, 'duration_s must be a finite number in [0, 7200] s, got None'),
        (10**400, {}, 'duration_s must be a finite number in [0, 7200] s, got ' + '1' + '0' * 400),
    ],
)
def test_a_value_out_of_range_is_one_message_naming_it(
    value: object, kwargs: dict[str, bool], text: str
) -> None:
    with pytest.raises(RangeError) as err:
        check_range('duration_s', value, 0.0, 7200.0, unit='s', **kwargs)
    assert str(err.value) == text
    assert err.value.name == 'duration_s'
    assert err.value.value is value
    assert text == f'duration_s must be {err.value.requirement}, got {value!r}'


def test_values_in_range_come_back_as_floats() -> None:
    assert check_range('x', 0.0, 0.0, 1.0) == 0.0
    assert check_range('x', 1.0, 0.0, 1.0) == 1.0
    assert check_range('x', '0.5', 0.0, 1.0) == 0.5  # the text of a number (an option)
    assert isinstance(check_range('x', np.float32(0.25), 0.0, 1.0), float)
    assert check_range('x', -1e300) == -1e300  # no bounds: any finite number


def test_infinity_only_where_allowed_and_said_so() -> None:
    with pytest.raises(RangeError, match=r'^x must be a finite number, got inf$'):
        check_range('x', math.inf)
    assert check_range('x', math.inf, 0.0, lo_open=True, allow_inf=True) == math.inf
    with pytest.raises(RangeError, match=r'^x must be in \(0, inf\] s, got 0\.0$'):
        check_range('x', 0.0, 0.0, lo_open=True, unit='s', allow_inf=True)
    with pytest.raises(RangeError, match=r'^x must be a number in \(0, inf\], got nan$'):
        check_range('x', math.nan, 0.0, lo_open=True, allow_inf=True)


def test_an_integer_is_compared_exactly() -> None:
    # 2**62 + 1 is 2**62 as a float: compared as a float it would pass
    assert check_range('stamp', 2**62, 0, 2**62) == float(2**62)
    with pytest.raises(RangeError, match='stamp must be in'):
        check_range('stamp', 2**62 + 1, 0, 2**62)


def test_interval_bounds_show_as_written_in_a_scaled_unit() -> None:
    ppm = 1e-6
    assert interval(-0.1 / ppm, 0.1 / ppm) == '[-100000, 100000]'  # not 100000.00000000001
    assert interval(0.0, math.pi) == '[0, 3.14159265359]'
    assert interval(-math.inf, math.inf) == '(-inf, inf)'
    assert interval(0.0, math.inf, lo_open=True, allow_inf=True) == '(0, inf]'


def test_check_integer_takes_integers_only() -> None:
    assert check_integer('encoder_cpr', 2500, 1) == 2500
    assert check_integer('encoder_cpr', np.int64(3), 1) == 3
    for bad in (2500.0, True, '3'):
        with pytest.raises(RangeError, match=r'^encoder_cpr must be an integer in \[1, inf\)'):
            check_integer('encoder_cpr', bad, 1)
    with pytest.raises(RangeError, match=r'^encoder_cpr must be in \[1, inf\), got 0$'):
        check_integer('encoder_cpr', 0, 1)
