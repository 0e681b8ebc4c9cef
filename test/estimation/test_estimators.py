"""The GS roll reference and the paper's estimator on synthetic arrays with known answers.

Synthetic flight: true roll angle Γ(t) in closed form; the SINS roll gyro outputs the
interval-average rate times (1 + Δ1); the platform is held still in inertial space, so its
angle relative to the body is α = α0 − Γ, read by the encoder with an angle-periodic error
e(α) = A·sin α and ×4 quadrature counts; the platform MEMS gyro reads only its bias.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest

from rollsf_ros.estimation.estimators import (
    IntervalEstimate,
    PaperEstimator,
    correction_schedule,
    gs_roll,
    paper_estimates,
)
from rollsf_ros.models import budget_terms as bd
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, PPM

DT = 1e-3
PERIOD = 5.0
SF = 600 * PPM
GS_BIAS = bd.gs_bias(10 * DEG_PER_HOUR, 7 * DEG_PER_HOUR)  # 12.2 °/h = 3.39e-3 °/s
ENC_AMP = 20 * ARCMIN
CPR = 2500


@dataclasses.dataclass
class Flight:
    t: np.ndarray
    gamma: np.ndarray  # true roll angle, rad
    roll_rate: np.ndarray
    residual_rate: np.ndarray
    encoder_angle: np.ndarray


def flight(
    angle: Callable[[np.ndarray], np.ndarray],
    *,
    duration: float = 60.0,
    sf: float = SF,
    enc_amp: float = 0.0,
    cpr: int | None = None,
    bias: float = 0.0,
    alpha0: float = 0.7,
) -> Flight:
    n = round(duration / DT)
    t = np.arange(n + 1) * DT
    gamma = angle(t)
    true_rate = np.concatenate(([0.0], np.diff(gamma) / DT))  # average over (t[k-1], t[k]]
    alpha = alpha0 - gamma
    enc = alpha + enc_amp * np.sin(alpha)
    if cpr is not None:
        q = 2 * math.pi / (4 * cpr)
        enc = np.floor(enc / q) * q
    residual = np.full(n + 1, bias)
    residual[0] = 0.0
    return Flight(t, gamma, (1 + sf) * true_rate, residual, enc)


def spin(rate_dps: float) -> Callable[[np.ndarray], np.ndarray]:
    return lambda t: rate_dps * DEG * t


def residual_sf(est: list[IntervalEstimate], sf: float = SF) -> np.ndarray:
    """SF error left after applying each interval's K: K·(1 + Δ1) − 1."""
    return np.array([e.correction * (1 + sf) - 1 for e in est])


def run(f: Flight, **kw: object) -> list[IntervalEstimate]:
    kw.setdefault('dt', DT)
    return paper_estimates(f.t, f.roll_rate, f.residual_rate, f.encoder_angle, PERIOD, **kw)  # type: ignore[arg-type]


def same(a: list[IntervalEstimate], b: list[IntervalEstimate]) -> bool:
    """Field-by-field identity, NaN equal to NaN."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        for fx, fy in zip(dataclasses.astuple(x), dataclasses.astuple(y), strict=True):
            if isinstance(fx, float):
                if not (fx == fy or (math.isnan(fx) and math.isnan(fy))):
                    return False
            elif fx != fy:
                return False
    return True


# --- GS roll ----------------------------------------------------------------------------


def test_gs_roll_bias_grows_as_bias_times_t() -> None:
    f = flight(spin(3600), bias=GS_BIAS)
    err = gs_roll(f.residual_rate, f.encoder_angle, DT) - (f.gamma - 0.7)
    # The MEMS bias integrates to bias·t (row 0 is empty); 1e-9 rad covers rounding of
    # angles up to 3800 rad.
    assert np.max(np.abs(err - GS_BIAS * f.t)) < 1e-9
    # 60 s at 12.2 °/h is 0.2°.
    assert err[-1] / DEG == pytest.approx(0.2034, abs=1e-4)


def test_gs_roll_unwraps_a_wrapped_encoder() -> None:
    f = flight(spin(5400), duration=2.0)
    wrapped = np.mod(f.encoder_angle, 2 * math.pi)
    a = gs_roll(f.residual_rate, f.encoder_angle, DT)
    b = gs_roll(f.residual_rate, wrapped, DT)
    # Same up to the constant offset of the first reading; 1e-9 rad is rounding.
    assert np.max(np.abs((a - a[0]) - (b - b[0]))) < 1e-9


# --- Paper estimator: exact recovery ------------------------------------------------------


def varying(t: np.ndarray) -> np.ndarray:
    """Γ for ω(t) = 2π·(10 + 2·sin 0.3t) rad/s (8-12 Hz)."""
    return 2 * math.pi * (10 * t - (2 / 0.3) * (np.cos(0.3 * t) - 1))


def test_ideal_gs_recovers_sf_exactly() -> None:
    f = flight(varying)
    paper = run(f)
    exact = run(f, method='paper_exact')
    assert len(paper) == 12
    assert all(e.accepted for e in paper + exact)
    # 'paper' measures Δ1 against ∫ω_x (eq. 2): Δ1/(1 + Δ1); 'paper_exact' against the GS
    # angle: Δ1. 1e-9 allows the rounding of ~1e3 rad sums.
    for e in paper:
        assert abs(e.sf_error - SF / (1 + SF)) < 1e-9
    for e in exact:
        assert abs(e.sf_error - SF) < 1e-9
    # Both K are then the exact inverse of (1 + Δ1).
    assert np.max(np.abs(residual_sf(paper))) < 1e-9
    assert np.max(np.abs(residual_sf(exact))) < 1e-9


def test_dt_inferred_from_the_stamps() -> None:
    f = flight(varying, enc_amp=ENC_AMP)
    a = run(f)
    b = run(f, dt=None)
    # The median stamp step is DT to ~1e-13 (stamps k·DT carry rounding).
    assert np.max(np.abs(residual_sf(a) - residual_sf(b))) < 1e-9


def test_estimates_are_increments_of_gs_roll_and_sins() -> None:
    f = flight(varying, enc_amp=ENC_AMP, cpr=CPR, bias=GS_BIAS)
    est = run(f)
    gs = gs_roll(f.residual_rate, f.encoder_angle, DT)
    sins = np.cumsum(f.roll_rate * DT)
    ends = np.array([0] + [round(e.t_end / DT) for e in est])
    assert [e.samples for e in est] == [5000] * 12
    # 1e-9 rad: the kernel sums per interval, the reference over the whole flight.
    assert np.max(np.abs([e.gs_increment for e in est] - np.diff(gs[ends]))) < 1e-9
    assert np.max(np.abs([e.sins_increment for e in est] - np.diff(sins[ends]))) < 1e-9
    for e in est:
        assert e.roll_difference == e.sins_increment - e.gs_increment
        assert e.t_end - e.t_start == pytest.approx(PERIOD, abs=1e-9)


def test_wrapped_encoder_gives_the_same_estimates() -> None:
    f = flight(spin(3000), enc_amp=ENC_AMP, bias=GS_BIAS)
    a = run(f)
    f.encoder_angle = np.mod(f.encoder_angle, 2 * math.pi) - math.pi
    b = run(f)
    # Unwrapping by whole turns changes only rounding: 1e-12 of SF.
    assert np.max(np.abs(residual_sf(a) - residual_sf(b))) < 1e-12


# --- Paper estimator: within the error budget -----------------------------------------------


@pytest.mark.parametrize('rate_dps', [900.0, 2000.0, 3600.0, 5400.0])
def test_estimates_within_eq7_budget(rate_dps: float) -> None:
    """Every interval's residual SF is within eq. (7) (corrected, ideal GS: ω_n = 0), taken
    per interval: the encoder error enters the GS increment at both interval ends, so the
    bound has 2·(A + q/2) — amplitude plus half a count at each end."""
    f = flight(spin(rate_dps), enc_amp=ENC_AMP, cpr=CPR, bias=GS_BIAS)
    res = residual_sf(run(f))
    q = 2 * math.pi / (4 * CPR)
    bound = bd.correction_error_worst_case(
        rate_dps * DEG, PERIOD, GS_BIAS, 0.0, 0.0, ENC_AMP + q / 2
    )
    assert np.max(np.abs(res)) <= bound
    # And the correction leaves far less than the 600 ppm it removes (bound < 160 ppm).
    assert np.max(np.abs(res)) < 0.27 * SF


def test_encoder_phase_sets_the_residual() -> None:
    """METHOD.md's simulation finding, reproduced.

    The estimate uses the GS angle only at the interval ends, so the encoder's periodic
    error enters as e(α_i) − e(α_{i-1}). At 900 °/s an interval of 5 s is 12.5 turns:
    consecutive ends are half a turn apart, e = A·sin α flips sign between them, and each
    interval carries ±2·A·sin(α_i) ≈ ±2·20′·0.64 against 4500°, i.e. about ±95 ppm with
    the sign alternating from one interval to the next; eq. (7)'s single-Δenc ideal-GS
    figure (78 ppm) is exceeded. At 3600 °/s 5 s is exactly 50 turns: both ends see the
    same encoder error (and the same quantisation), it cancels, and only the MEMS bias is
    left, 12.2 °/h · 5 s / 18000° ≈ 1 ppm.
    """
    slow = residual_sf(run(flight(spin(900), enc_amp=ENC_AMP, cpr=CPR, bias=GS_BIAS)))
    # METHOD.md: "swings by ±95 ppm"; the brief's window 50-150 ppm.
    assert 50 * PPM < np.max(np.abs(slow)) < 150 * PPM
    # It varies interval to interval: alternating sign, spread > 150 ppm.
    assert np.ptp(slow) > 150 * PPM
    assert np.all(np.sign(slow[1:]) == -np.sign(slow[:-1]))
    ideal_budget = bd.correction_error(900 * DEG, PERIOD, GS_BIAS, 0.0, 0.0, ENC_AMP)
    assert np.max(np.abs(slow)) > ideal_budget
    fast = residual_sf(run(flight(spin(3600), enc_amp=ENC_AMP, cpr=CPR, bias=GS_BIAS)))
    # "falls to a few ppm": < 10 ppm; the bias alone is 0.94 ppm.
    assert np.max(np.abs(fast)) < 10 * PPM
    assert np.abs(fast) == pytest.approx(GS_BIAS * PERIOD / (3600 * DEG * PERIOD), rel=0.05)


# --- Rejection ------------------------------------------------------------------------------


@pytest.fixture(scope='module')
def alternating() -> Flight:
    """900 °/s with the encoder error: K differs interval to interval, so a held K shows."""
    return flight(spin(900), enc_amp=ENC_AMP, cpr=CPR, bias=GS_BIAS)


@pytest.fixture(scope='module')
def clean(alternating: Flight) -> list[IntervalEstimate]:
    return run(alternating)


def _cut(f: Flight, keep: np.ndarray) -> Flight:
    return Flight(
        f.t[keep], f.gamma[keep], f.roll_rate[keep], f.residual_rate[keep], f.encoder_angle[keep]
    )


def _held(est: list[IntervalEstimate], i: int) -> None:
    """Interval i (0-based) rejected and its K the previous one."""
    assert not est[i].accepted
    assert est[i].correction == est[i - 1].correction


def test_gimbal_saturation_flag_rejects_and_holds(
    alternating: Flight, clean: list[IntervalEstimate]
) -> None:
    flags = np.zeros(alternating.t.size, dtype=bool)
    flags[12_345] = True  # interval 3: (10, 15] s
    est = run(alternating, flags=flags)
    _held(est, 2)
    assert est[2].reason == 'gimbal_saturation'
    assert clean[2].correction != clean[1].correction
    assert same(est[3:], [dataclasses.replace(e) for e in clean[3:]])


def test_saturation_detected_from_the_ranges(alternating: Flight) -> None:
    f = dataclasses.replace(
        alternating,
        residual_rate=alternating.residual_rate.copy(),
        roll_rate=alternating.roll_rate.copy(),
    )
    f.residual_rate[7_000] = 300 * DEG  # at the GYPRO4300's range
    f.roll_rate[22_000] = 9000 * DEG  # at the SIIMU02's range
    est = run(f, residual_rate_limit=300 * DEG, roll_rate_limit=9000 * DEG)
    assert [e.reason for e in est[:6]] == ['', 'gimbal_saturation', '', '', 'imu_saturation', '']
    imu = np.zeros(f.t.size, dtype=bool)
    imu[40_000] = True  # a given IMU flag, interval 8
    assert run(alternating, imu_flags=imu)[7].reason == 'imu_saturation'


def test_gap_inside_an_interval(alternating: Flight, clean: list[IntervalEstimate]) -> None:
    keep = np.ones(alternating.t.size, dtype=bool)
    keep[7_000:7_010] = False  # 10 samples missing in interval 2
    est = run(_cut(alternating, keep))
    _held(est, 1)
    assert est[1].reason == 'gap'
    assert est[1].samples == 4990
    # The next interval starts at the intact boundary sample: the clean estimate.
    assert same(est[2:], clean[2:])


def test_gap_across_a_boundary_and_a_whole_interval(
    alternating: Flight, clean: list[IntervalEstimate]
) -> None:
    keep = np.ones(alternating.t.size, dtype=bool)
    keep[9_990:10_020] = False  # across t = 10 s, the end of interval 2
    est = run(_cut(alternating, keep))
    assert [e.reason for e in est[:4]] == ['', 'gap', 'gap', '']
    assert est[2].correction == est[0].correction
    assert same(est[3:], clean[3:])
    keep[:] = True
    keep[8_000:17_000] = False  # 9 s: interval 3 (10-15 s) has no sample at all
    est = run(_cut(alternating, keep))
    assert [e.index for e in est] == [1, 2, 4, 5, 6, 7, 8, 9, 10, 11, 12]
    assert [e.reason for e in est[:4]] == ['', 'gap', 'gap', '']
    assert est[2].correction == est[0].correction


def test_nonfinite_encoder_at_a_boundary_rejects_both_sides(
    alternating: Flight, clean: list[IntervalEstimate]
) -> None:
    f = dataclasses.replace(alternating, encoder_angle=alternating.encoder_angle.copy())
    f.encoder_angle[10_000] = math.nan  # the boundary sample t = 10 s
    est = run(f)
    assert [e.reason for e in est[:4]] == ['', 'nonfinite', 'nonfinite', '']
    assert est[2].correction == est[0].correction
    assert same(est[3:], clean[3:])
    g = dataclasses.replace(alternating, roll_rate=alternating.roll_rate.copy())
    g.roll_rate[31_000] = math.inf
    assert run(g)[6].reason == 'nonfinite'


def test_stamp_backwards_is_skipped_and_counted(
    alternating: Flight, clean: list[IntervalEstimate]
) -> None:
    f = alternating
    k = 6_000

    def ins(a: np.ndarray, v: float) -> np.ndarray:
        return np.insert(a, k + 1, v)

    g = Flight(
        ins(f.t, f.t[k - 3]),
        ins(f.gamma, 0.0),
        ins(f.roll_rate, 0.0),
        ins(f.residual_rate, 0.0),
        ins(f.encoder_angle, 0.0),
    )
    est = PaperEstimator(PERIOD, dt=DT)
    out = est.update_arrays(g.t, g.roll_rate, g.residual_rate, g.encoder_angle)
    assert out[1].reason == 'stamp_backwards'
    assert out[1].samples == 5000
    assert est.counters['stamp_backwards'] == 1
    assert same(out[2:], clean[2:])


def test_low_rate_is_rejected() -> None:
    # 100 °/s sweeps 500° in 5 s, under the 10-turn minimum.
    f = flight(spin(100))
    est = run(f)
    assert {e.reason for e in est} == {'low_rate'}
    assert np.all(correction_schedule(f.t, est) == 1.0)


# --- Streaming ------------------------------------------------------------------------------


def test_chunked_update_equals_one_shot(alternating: Flight) -> None:
    f = dataclasses.replace(alternating, encoder_angle=alternating.encoder_angle.copy())
    f.encoder_angle[20_000] = math.nan
    keep = np.ones(f.t.size, dtype=bool)
    keep[33_000:33_050] = False
    f = _cut(f, keep)
    flags = np.zeros(f.t.size, dtype=bool)
    flags[45_000] = True
    one = PaperEstimator(PERIOD, dt=DT)
    whole = one.update_arrays(f.t, f.roll_rate, f.residual_rate, f.encoder_angle, flags)
    rng = np.random.default_rng(7)
    cuts = np.sort(rng.integers(0, f.t.size, 400))
    cuts = np.concatenate(([0], cuts, [10_000, 10_000, 10_001], [f.t.size]))  # 0, 1-sample
    cuts.sort()
    chunked = PaperEstimator(PERIOD, dt=DT)
    parts: list[IntervalEstimate] = []
    for a, b in itertools.pairwise(cuts):
        parts += chunked.update_arrays(
            f.t[a:b], f.roll_rate[a:b], f.residual_rate[a:b], f.encoder_angle[a:b], flags[a:b]
        )
    assert len(whole) == 12
    assert same(whole, parts)
    assert one.counters == chunked.counters
    assert one.correction == chunked.correction


def test_correction_schedule(alternating: Flight, clean: list[IntervalEstimate]) -> None:
    k = correction_schedule(alternating.t, clean)
    assert np.all(k[alternating.t <= 5.0] == 1.0)
    assert k[5_000] == 1.0
    assert k[5_001] == clean[0].correction
    assert k[10_000] == clean[0].correction
    assert k[10_001] == clean[1].correction
    assert k[-1] == clean[10].correction  # t = 60 s ends interval 12
    assert correction_schedule(alternating.t, []).tolist() == [1.0] * alternating.t.size


# --- Validation -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'period_s': 0.0}, 'period_s'),
        ({'period_s': math.nan}, 'period_s'),
        ({'method': 'kalman'}, 'method'),
        ({'dt': -1e-3}, 'dt'),
        ({'period_s': 1e-3}, 'period_s'),
        ({'min_swept_angle': -1.0}, 'min_swept_angle'),
        ({'roll_rate_limit': 0.0}, 'roll_rate_limit'),
    ],
)
def test_bad_parameters(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {'period_s': PERIOD, 'dt': DT, **kwargs}
    with pytest.raises(ValueError, match=match):
        PaperEstimator(**args)  # type: ignore[arg-type]


def test_bad_shapes() -> None:
    est = PaperEstimator(PERIOD, dt=DT)
    with pytest.raises(ValueError, match='roll_rate'):
        est.update_arrays(np.zeros(3), np.zeros(2), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='flags'):
        est.update_arrays(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(2, bool))
    with pytest.raises(ValueError, match='residual_rate'):
        gs_roll(np.zeros(3), np.zeros(4), DT)
    assert est.update_arrays([], [], [], []) == []
