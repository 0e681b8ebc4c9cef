"""The report from a bag alone: what a flight without truth shows, and the same figures
where the truth can check them."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, jazzy_typestore, read_raw
from rollsf_ros.cli import main
from rollsf_ros.commands import run_replay
from rollsf_ros.models.paper_figures import PAPER_ENCODER_ERROR_DEG, PAPER_GRAVITY
from rollsf_ros.models.units import ARCMIN, DEG, G0, PPM
from rollsf_ros.report import (
    ESTIMATOR_INPUTS,
    INTERVAL_BUDGET_FIELDS,
    build_report,
    format_table,
)
from rollsf_ros.report.model import BudgetFigures
from rollsf_ros.run_config import load_config

if TYPE_CHECKING:
    from rollsf_ros.report import Report

BAGS = Path(__file__).resolve().parents[2] / 'bags'
PAPER = BAGS / 'paper_3600'  # 10 s at 3600 °/s, lanes raw and paper, 1 kHz sensors
DROPPED = range(2000, 2050)  # /imu/data messages left out: a 51 ms stamp step
SATURATED = range(6000, 6100)  # /gimbal/imu messages set past the ±300 °/s range
FAKE_RATE = 6.0  # rad/s (344 °/s): the clipped reading of a dragged platform


@pytest.fixture(scope='module')
def real_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper flight as a real vehicle's bag: no truth, a gap, a saturated stretch."""
    path = tmp_path_factory.mktemp('real') / 'flight'
    raw = read_raw(PAPER)
    store = jazzy_typestore()
    kept = {t: ty for t, ty in raw.types.items() if not t.startswith('/truth/')}
    index: dict[str, int] = {}
    with BagWriter(path) as bag:
        for topic, msgtype in kept.items():
            bag.add_topic(topic, msgtype, qos.qos_for_topic(topic))
        for topic, log_ns, data in raw.messages:
            if topic not in kept:
                continue
            i = index[topic] = index.get(topic, -1) + 1
            if topic == '/imu/data' and i in DROPPED:
                continue
            if topic == '/gimbal/imu' and i in SATURATED:
                msg: Any = store.deserialize_cdr(data, 'sensor_msgs/msg/Imu')
                msg.angular_velocity.x = FAKE_RATE
                data = bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/Imu'))
            bag.write(topic, log_ns, data)
    return path


@pytest.fixture(scope='module')
def real_report(real_flight: Path) -> Report:
    return build_report(real_flight)


def test_without_truth_the_report_says_what_the_sensors_show(real_report: Report) -> None:
    r = real_report
    assert r.truth is False
    assert math.isnan(r.true_sf_error_ppm)
    assert r.lost_messages is None  # a bag alone
    assert r.duration_s == pytest.approx(10.0)
    # Measured spin: (1 + Δ1)·3600 °/s, Δ1 ≈ 600 ppm.
    assert r.mean_spin_rate_dps == pytest.approx(3600.0 * (1 + 600e-6), abs=0.5)
    paper = r.lanes['paper']
    assert [iv.index for iv in paper.intervals] == [1, 2]
    assert [iv.t_end_s for iv in paper.intervals] == pytest.approx([5.0, 10.0])
    assert all(iv.accepted for iv in paper.intervals)
    for iv in paper.intervals:  # K = 1 − Δ1 (eq. 3), the two as the corrector published
        assert iv.correction == pytest.approx(1.0 - iv.sf_error_ppm * PPM, abs=1e-12)
    assert r.lanes['raw'].intervals == []
    text = format_table(r)
    assert 'no truth topics' in text
    assert 'paper: K per correction interval' in text


def test_gaps_and_saturation_are_found(real_report: Report) -> None:
    gap = real_report.gaps['/imu/data']
    assert gap['count'] == 1
    assert gap['missing_samples'] == len(DROPPED)
    assert gap['first'] == [{'t_s': pytest.approx(DROPPED.start * 1e-3), 'missing': len(DROPPED)}]
    assert real_report.gaps['/gimbal/imu']['count'] == 0
    sat = real_report.saturation
    assert sat['range_dps'] == 300.0
    assert sat['samples'] == len(SATURATED)
    assert sat['span_count'] == 1
    assert sat['spans'][0]['t_start_s'] == pytest.approx(SATURATED.start * 1e-3)
    assert sat['spans'][0]['t_end_s'] == pytest.approx((SATURATED.stop - 1) * 1e-3)
    assert sat['max_abs_rate_dps'] == pytest.approx(FAKE_RATE / DEG)


def test_sins_minus_gs_leaves_out_what_it_cannot_know(real_report: Report) -> None:
    """The roll difference over the flight gives the SF error (eq. 2 over 10 s), the gap
    bridged as the lanes bridge it and the saturated stretch left out; the lanes'
    difference shows the correction."""
    imu = real_report.sins_minus_gs['imu']
    assert imu['excluded_samples'] == len(SATURATED)
    assert imu['bridged_samples'] == len(DROPPED)
    full = build_report(PAPER)  # the same flight with its truth
    # The GS error over the flight: the encoder's ±20′ at both ends over 36000° swept
    # (18.5 ppm, eq. 7) and 5 ppm for the platform gyro; 150 samples fewer change it little.
    bound = 2 * 20 * ARCMIN / (3600 * DEG * 10) / PPM + 5
    assert abs(imu['apparent_sf_error_ppm'] - full.true_sf_error_ppm) < bound
    assert abs(full.sins_minus_gs['imu']['apparent_sf_error_ppm'] - full.true_sf_error_ppm) < bound
    # Raw lane: the same gyro data integrated by the strapdown: the same difference as the
    # IMU's in the complete flight (to the encoder's ±20′ at two ends).
    raw = full.sins_minus_gs['raw']['final_deg']
    assert raw == pytest.approx(full.sins_minus_gs['imu']['final_deg'], abs=2 * 20 / 60)
    # Paper lane without truth: as with it (the gap bridged, not its whole 10 Hz output
    # steps dropped), less the saturated stretch (6.0-6.1 s, after the first K): there the
    # corrected lane's difference grows by ≤ 10 ppm of 360°, and the GS error it leaves
    # out is ≤ 1 encoder count at each end (the stretch is one turn: the ±20′ periodic
    # error comes back to its value).
    paper = real_report.sins_minus_gs['paper']['final_deg']
    want = full.sins_minus_gs['paper']['final_deg']
    assert paper == pytest.approx(want, abs=2 * 0.036 + 10e-6 * 360)


def test_with_truth_the_difference_matches_the_roll_error() -> None:
    """Where the truth can check it, the GS difference tracks the lanes' true roll error."""
    full = build_report(PAPER)
    for lane in ('raw', 'paper'):
        err = full.lanes[lane].final_roll_error_deg
        # the GS's own error: the encoder's ±20′ (0.33°) at two ends
        assert full.sins_minus_gs[lane]['final_deg'] == pytest.approx(err, abs=2 * 20 / 60)


def test_rejected_intervals_come_from_diagnostics() -> None:
    r = build_report(BAGS / 'gimbal_friction')
    paper = r.lanes['paper']
    assert paper.rejected_intervals == 1
    first = paper.intervals[0]
    assert (first.accepted, first.reason, first.correction) == (
        False,
        'gimbal_saturation',
        1.0,
    )
    assert any('interval 1 rejected: gimbal_saturation' in x['message'] for x in r.rejections)
    assert r.saturation['samples'] > 0
    assert 'rejected: gimbal_saturation, K held' in format_table(r)


def test_rollsf_report_writes_next_to_the_bag_by_default(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / 'flight'
    shutil.copytree(BAGS / 'gimbal_friction', bag)
    (bag / 'report.json').unlink()
    assert main(['report', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'spin 4140 °/s' in out  # 5400 → 2880 °/s
    for name in (
        'report.json',
        'roll_error.png',
        'correction.png',
        'sins_minus_gs.png',
        'residual_rate.png',
    ):
        assert (bag / name).is_file(), name
    doc = json.loads((bag / 'report.json').read_text())
    assert doc['truth'] is True
    assert set(doc['message_counts']) >= set(ESTIMATOR_INPUTS)
    elsewhere = tmp_path / 'plots'
    assert main(['report', str(bag), '--out', str(elsewhere)]) == 0
    assert (elsewhere / 'report.json').is_file()


# ------------------------------------------------------------------- the error budget

EVERY_LANE = [
    'sins_integrator.output_rate_hz=10.0',
    'rollsf.lanes=[raw,paper,kalman,kalman_aided]',
]
BUDGET_KEYS = {
    'roll_error_deg',
    'lateral_error_m',
    'vertical_error_m',
    'final_roll_error_deg',
    'rate_error_ppm',
    'drift_removed_pct',
}


@pytest.fixture(scope='module')
def every_lane(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper flight replayed through all four kinds of lane (≈7 s), with its outputs."""
    out = tmp_path_factory.mktemp('lanes') / 'replay'
    assert run_replay(load_config(sets=EVERY_LANE), PAPER, out, progress=False) == 0
    return out


@pytest.fixture(scope='module')
def every_report(every_lane: Path) -> Report:
    return build_report(every_lane)


def test_raw_lane_budget_is_its_drift(every_report: Report) -> None:
    """The raw drift IS Δ1·ω·t (eq. 4): the corrected budget must match the measurement."""
    raw = every_report.lanes['raw']
    b = raw.budget.corrected
    # 1 %: the strapdown's coning/sculling and the level-flight dynamics (docs/results.md: ±1 %).
    assert b.roll_error_deg['10'] == pytest.approx(abs(raw.roll_error_deg['10']), rel=0.01)
    # Lateral: ∬g·sin φ of the same drift, 1 % for the same reason.
    assert b.lateral_error_m['10'] == pytest.approx(abs(raw.lateral_error_m['10']), rel=0.01)
    # Vertical: ∬g·(1 − cos φ) is 6 m beside the strapdown's own vertical channel: 5 %.
    assert b.vertical_error_m['10'] == pytest.approx(abs(raw.vertical_error_m['10']), rel=0.05)
    assert b.rate_error_ppm == pytest.approx(every_report.true_sf_error_ppm, rel=1e-12)
    assert b.drift_removed_pct == 0.0


def test_printed_and_corrected_differ_where_the_paper_is_off(every_report: Report) -> None:
    """METHOD.md: Table 2's Δr_z is ~344× eq. (8); the aided roll keeps Δenc only as printed."""
    raw = every_report.lanes['raw'].budget
    ratio = raw.printed.lateral_error_m['10'] / raw.corrected.lateral_error_m['10']
    # 6·180/π·(9.84/g0) = 345 against eq. (8); the exact ∬g·sin φ is 6(x − sin x)/x³ of
    # eq. (8) for the drift x = Δ1·ω·t (0.38 rad at 10 s). 0.5 %: the trapezoid sums.
    x = every_report.true_sf_error_ppm * PPM * 3600 * DEG * 10
    exact_over_eq8 = 6 * (x - math.sin(x)) / x**3
    assert ratio == pytest.approx(6 / DEG * PAPER_GRAVITY / G0 / exact_over_eq8, rel=0.005)
    assert raw.printed.vertical_error_m['10'] == 0.0  # the paper has none
    assert raw.corrected.vertical_error_m['10'] > 1.0
    aided = every_report.lanes['kalman_aided'].budget
    gap = aided.printed.roll_error_deg['10'] - aided.corrected.roll_error_deg['10']
    # Δenc = 0.33° counted as printed, fitted away as corrected; the bias terms differ by
    # 3.39e-3 − 3.3e-3 °/s over 10 s (−0.001°).
    assert gap == pytest.approx(PAPER_ENCODER_ERROR_DEG, abs=2e-3)
    paper = every_report.lanes['paper'].budget
    # Eq. (7) as printed counts Δenc once, the worst case twice: 18 ppm more at 3600 °/s, 5 s.
    assert paper.corrected.rate_error_ppm - paper.printed.rate_error_ppm > 10.0
    for lane in every_report.lanes.values():
        assert lane.budget is not None, lane.name
        assert lane.budget.inputs.kind == lane.name  # the lanes here are named by kind


def test_the_budget_figures_are_the_report_s() -> None:
    assert {f.name for f in fields(BudgetFigures)} >= BUDGET_KEYS


def test_paper_lane_delta_k_within_eq7_bound() -> None:
    """Each accepted interval's own δK lies inside the eq. (7) worst case (2·Δenc): the
    ideal-gimbal flight, and the decay where the encoder phase makes δK swing by ±80 ppm."""
    for name in ('paper_3600', 'spin_decay_15_5hz'):
        paper = build_report(BAGS / name).lanes['paper']
        accepted = [iv for iv in paper.intervals if iv.accepted]
        assert accepted, name
        for iv in accepted:
            assert abs(iv.simulated_dk_ppm) <= iv.eq7_corrected_ppm, (name, iv)
        # The lane's roll at the end is inside its corrected budget (a worst case), and
        # the drift it removes at least the budget's.
        b = paper.budget.corrected
        assert abs(paper.final_roll_error_deg) <= b.final_roll_error_deg, name
        assert paper.drift_removed_pct >= b.drift_removed_pct, name


def test_rejected_interval_shows_why() -> None:
    """Gimbal friction: the saturated interval's ω_n and eq. (7) say why it was rejected."""
    first, *rest = build_report(BAGS / 'gimbal_friction').lanes['paper'].intervals
    assert first.accepted is False
    # The platform dragged past the ±300 °/s range for 1.5 s of the 2 s interval.
    assert first.residual_rate_dps > 200.0
    assert all(iv.residual_rate_dps < 0.5 * first.residual_rate_dps for iv in rest)
    # The estimate it did not publish is off by far more than the eq. (7) bound.
    assert abs(first.simulated_dk_ppm) > 10 * first.eq7_corrected_ppm
    # As printed (280e-3 for 280 ppm) eq. (7) is 10³ times the corrected ΔSF_GS·ω_n term.
    assert first.eq7_printed_ppm > 100 * first.eq7_corrected_ppm
    for iv in rest:
        assert abs(iv.simulated_dk_ppm) <= iv.eq7_corrected_ppm, iv


def test_kalman_lanes_budget_is_the_gs_floor(every_report: Report) -> None:
    """The Kalman lanes' floor is Δ0GS/ω (0.94 ppm at 3600 °/s); the aided lane's roll
    stays inside the GS roll error of eq. (9), the plain one at the first interval's drift."""
    aided, plain = every_report.lanes['kalman_aided'], every_report.lanes['kalman']
    floor = aided.budget.corrected.rate_error_ppm
    assert floor == pytest.approx(12.2066 / 3600 / 3600 / PPM, rel=1e-4)
    assert plain.budget.corrected.rate_error_ppm == floor
    # Δ0GS·t = 0.034° at 10 s is a 1σ figure: one flight's roll against it is one draw
    # (other seeds exceed it); the aided lane's roll against its floor over 20 seeds is
    # test/test_flight_targets.py's (NEES and coverage of the filter's own 1σ).
    assert aided.budget.corrected.roll_error_deg['10'] == pytest.approx(
        12.2066 / 3600 * 10, rel=1e-4)
    # Plain: Δ1·ω·5 s kept (no reset); 0.5 % for the whole flight's Δ1 against the first 5 s.
    assert abs(plain.roll_error_deg['10']) == pytest.approx(
        plain.budget.corrected.roll_error_deg['10'], rel=0.005
    )


def test_report_json_and_plots_have_the_budget(every_lane: Path) -> None:
    doc = json.loads((every_lane / 'report.json').read_text())
    for name, lane in doc['lanes'].items():
        assert {'printed', 'corrected', 'basis'} <= set(lane['budget']), name
        assert set(lane['budget']['corrected']) >= BUDGET_KEYS, name
        for iv in lane['intervals']:
            assert set(INTERVAL_BUDGET_FIELDS) <= set(iv), (name, iv)
            assert iv['eq7_corrected_ppm'] > 0
            assert iv['residual_rate_dps'] >= 0
    for png in ('correction.png', 'residual_rate.png', 'roll_error.png', 'sins_minus_gs.png'):
        assert (every_lane / png).stat().st_size > 10_000, png  # a drawn figure, not empty
    text = format_table(build_report(every_lane))
    assert text.count('budget as printed') == text.count('budget corrected') == 4
    assert max(map(len, text.splitlines())) <= 100  # four lanes, Kalman intervals included
    assert 'eq7 corr ppm' in text
    assert 'sim δK ppm' in text
    # one flight is one draw: the table says so, and where the statistics are
    assert 'one draw: see docs/results.md for the statistics over 20 seeds' in text
    seeded = format_table(build_report(every_lane), draw='imu_simulator.seed 1, '
                          'gimbal_simulator.seed 2')
    assert 'one draw (seeds imu_simulator.seed 1, gimbal_simulator.seed 2)' in seeded


def test_drift_removed_is_from_the_largest_error_after_the_first_correction(
    every_report: Report,
) -> None:
    raw = every_report.lanes['raw']
    assert raw.drift_removed_pct == 0.0
    for lane in every_report.lanes.values():
        worst = lane.max_roll_error_after_first_deg
        assert lane.drift_removed_pct == pytest.approx(
            100.0 * (1.0 - worst / raw.max_roll_error_after_first_deg), rel=1e-12), lane.name
        # never more than the last sample alone would claim
        final = 100.0 * (1.0 - abs(lane.final_roll_error_deg) / abs(raw.final_roll_error_deg))
        assert lane.drift_removed_pct <= final + 1e-9, lane.name


def test_without_truth_eq7_but_no_budget(real_report: Report) -> None:
    """A real flight: eq. (7) from the sensors per interval, no truth to budget or simulate."""
    for lane in real_report.lanes.values():
        assert lane.budget is None
        for iv in lane.intervals:
            assert math.isnan(iv.simulated_dk_ppm)
    first, second = real_report.lanes['paper'].intervals
    # Interval 1, platform held (ω_n ≈ 0.06 °/s): the encoder term decides, counted twice
    # in the worst case (37 ppm) against once as printed (18 ppm + the 280e-3·ω_n term).
    assert first.eq7_corrected_ppm > first.eq7_printed_ppm > 0
    # Interval 2 holds the 0.1 s faked at 344 °/s: mean |ω_n| ≈ 7 °/s, and the paper's
    # 280e-3 for 280 ppm makes eq. (7) as printed 10× the corrected worst case.
    assert second.residual_rate_dps == pytest.approx(
        len(SATURATED) * 1e-3 * FAKE_RATE / DEG / 5.0, rel=0.05
    )
    assert second.eq7_printed_ppm > 10 * second.eq7_corrected_ppm


def test_a_long_lane_lists_its_ends_and_each_run_of_rejections() -> None:
    """An aided lane's 0.1 s intervals: the table keeps to the ends and the rejected runs."""
    report = build_report(BAGS / 'gimbal_friction')
    lane = report.lanes['paper']
    accepted = next(iv for iv in lane.intervals if iv.accepted)
    rejected = next(iv for iv in lane.intervals if not iv.accepted)
    lane.intervals = [
        replace(rejected if 10 <= i < 15 else accepted, index=i + 1) for i in range(40)
    ]
    text = format_table(report)
    listed = [line.split()[0] for line in text.splitlines() if line.startswith('  ')]
    table = listed[listed.index('#') + 1:listed.index('#') + 10]
    assert table == ['1', '2', '3', '…', '11', '…', '38', '39', '40']
    assert 'intervals 11–15 rejected: gimbal_saturation, K held' in text
    assert '33 intervals more in report.json: lanes.paper.intervals' in text
