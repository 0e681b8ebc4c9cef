"""An aided lane at its own period: statistics over a fixed seed list, on the offline chain.

The offline chain runs the nodes' models on the same parameters (the graph equals it bit
for bit: test_graph_estimators.py), so its figures are the graph's. Every target is a
statistic over SEEDS (IMU seed i, gimbal seed i + 1), never one draw. The figures measured
when these tests were written are in docs/aiding.md.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from rollsf_ros.estimation.filter_config import RollFilterConfig
from rollsf_ros.estimation.filter_estimate import FilterEstimate
from rollsf_ros.estimation.filters import KalmanRollEstimator
from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.graph import flight_nodes
from rollsf_ros.models.budget import BudgetInputs
from rollsf_ros.models.flight_budget import bridge_roll_sigma
from rollsf_ros.models.units import DEG
from rollsf_ros.montecarlo.metrics import track_frame_errors
from rollsf_ros.report import build_report, format_table
from rollsf_ros.report.table import WIDTH
from rollsf_ros.run_config import load_config
from rollsf_ros.runner import spin_graph
from tools.aiding_figures import span_figures

if TYPE_CHECKING:
    from rollsf_ros.flight.offline import OfflineRun
    from rollsf_ros.report import Report

SEEDS = range(1, 21)
HIGH_G = Path(__file__).resolve().parents[1] / 'config' / 'high_g.yaml'
SHORT_WEAVE = [  # config/high_g.yaml in 20 s: the 50 g weave from 8 s to 13 s
    'imu_simulator.duration_s=20.0',
    'imu_simulator.maneuver_start_s=8.0',
    'imu_simulator.maneuver_duration_s=5.0',
]


def flight(seed: int, sets: list[str], path: Path | None = None) -> OfflineRun:
    config = load_config(path, sets=[f'imu_simulator.seed={seed}',
                                     f'gimbal_simulator.seed={seed + 1}',
                                     'rollsf.lanes=[kalman_aided]', *sets])
    return simulate_offline(config)


def lane_figures(run: OfflineRun) -> dict[str, Any]:
    """What the tests assert on, from one flight's aided lane."""
    truth = run.vehicle.truth
    lane = run.lanes['kalman_aided']
    nav = lane.navigation
    err = nav.roll - truth.roll
    first_index, first = lane.aids[0]
    _, lateral, vertical = track_frame_errors(truth, nav)
    # the published roll's jumps: its step minus the true step, after the first correction
    jumps = np.abs(np.diff(err[first_index:]))
    return {
        'first_t': float(truth.t[first_index]),
        'first': first,
        'error_before_first': float(err[first_index - 1]),
        'later_steps': [abs(a) for _, a in lane.aids[1:]],
        'largest_jump': float(jumps.max()),
        'max_after_first': float(np.abs(err[first_index:]).max()),
        'lateral': abs(lateral),
        'vertical': abs(vertical),
        'step_limit': load_config().get('sf_corrector', 'max_roll_step_deg') * DEG,
    }


@pytest.fixture(scope='module')
def default_flights() -> list[dict[str, Any]]:
    # a perfect start: the GS floor alone (the figures below); from the launcher on the
    # alignment adds its own terms (test/test_flight_targets.py, docs/results.md)
    return [lane_figures(flight(seed, ['imu_simulator.alignment=perfect'])) for seed in SEEDS]


def test_the_default_scenarios_position_error_at_60_s(
    default_flights: list[dict[str, Any]],
) -> None:
    # The floor: the GS MEMS bias (12.2 °/h 1σ) is a roll error b·t, which level flight
    # turns into g·b·t³/6 ≈ 21 m 1σ of cross-track error at 60 s.
    lateral = np.array([f['lateral'] for f in default_flights])
    vertical = np.array([f['vertical'] for f in default_flights])
    assert np.median(lateral) <= 25.0
    assert np.percentile(lateral, 95) <= 60.0
    assert np.median(vertical) <= 10.0


def test_the_first_correction_comes_within_a_second_and_takes_the_error_grown(
    default_flights: list[dict[str, Any]],
) -> None:
    for f in default_flights:
        assert f['first_t'] <= 1.0
        # as large as the roll error grown until then (≈ 2.2 °/s × t at 600 ppm, 3600 °/s),
        # less what the filter has not yet seen after 0.1 s (measured ≤ 0.016°)
        assert f['first'] == pytest.approx(-f['error_before_first'], abs=0.03 * DEG)
        assert abs(f['first']) == pytest.approx(2.16 * DEG * f['first_t'], rel=0.2)


def test_after_the_first_correction_no_jump_exceeds_the_step_limit(
    default_flights: list[dict[str, Any]],
) -> None:
    for f in default_flights:
        assert max(f['later_steps']) <= f['step_limit'] * (1.0 + 1e-12)
        # the published roll: a correction plus what one sample's SF residual adds
        assert f['largest_jump'] <= f['step_limit'] + 0.001 * DEG


def test_a_large_correction_is_spread_over_intervals() -> None:
    # A 0.5° roll error appears after the first correction (the model's jump of a lost
    # angle, as a stamp gap): the lane takes it back in steps of max_roll_step_deg.
    dt, spin = 1e-3, 3600.0 * DEG
    n = 3000
    t = np.arange(n) * dt
    rate = np.full(n, spin * (1.0 + 600e-6))
    enc = np.mod(-spin * t, 2.0 * np.pi)
    residual = np.zeros(n)
    # the step limit alone: no NIS inflation (the unannounced jump is an inconsistency the
    # NIS gate would answer by trusting the GS less; test_filters checks that)
    cfg = RollFilterConfig(period_s=0.1, aid_roll=True, max_roll_step_deg=0.05, nis_gate=1e9)
    est = KalmanRollEstimator(cfg, dt=dt)
    out = est.update_arrays(t[:1000], rate[:1000], residual[:1000], enc[:1000])
    # the SINS loses 0.5° (a corrupted increment) at 1 s: the GS (absolute) shows it
    rate[1000] += 0.5 * DEG / dt
    out += est.update_arrays(t[1000:], rate[1000:], residual[1000:], enc[1000:])
    steps = np.array([e.roll_correction for e in out if e.roll_correction != 0.0])
    assert abs(steps[0]) > 0.1 * DEG  # the first: the error grown before it
    later = np.abs(steps[1:])
    assert later.max() <= 0.05 * DEG * (1.0 + 1e-12)
    # the filter takes part of the step for SF and bias at first; what it puts in the
    # roll goes in steps of 0.05°, several in a row
    assert np.sum(later >= 0.05 * DEG * (1.0 - 1e-9)) >= 3
    last = out[-1]
    assert isinstance(last, FilterEstimate)
    assert abs(last.lane_roll_error) < 0.05 * DEG


def test_a_saturated_span_is_bridged_on_the_sins_and_the_gs_re_anchored() -> None:
    # The platform slips at 1347 °/s for 0.2 s (the high_g flight's peak at friction 2.3)
    # while its ±300 °/s gyro reads 300 °/s: the GS misses 209° of platform motion. The
    # encoder keeps measuring; the lane, carried on its corrected SINS, must not take the
    # lost angle.
    dt, spin = 1e-3, 3600.0 * DEG
    n = 4000
    t = np.arange(n) * dt
    rate = np.full(n, spin * (1.0 + 600e-6))
    slip = np.where((t > 2.0) & (t <= 2.2), 1347.0 * DEG, 0.0)
    platform = np.concatenate(([0.0], np.cumsum(slip[1:] * dt)))
    enc = np.mod(platform - spin * t, 2.0 * np.pi)
    residual = np.clip(slip, -300.0 * DEG, 300.0 * DEG)
    cfg = RollFilterConfig(period_s=0.1, aid_roll=True, max_roll_step_deg=0.05)
    out = KalmanRollEstimator(cfg, dt=dt).update_arrays(t, rate, residual, enc)
    span = [e for e in out if 2.0 < e.t_end <= 2.25]
    assert span
    assert all(not e.accepted and e.reason == 'gimbal_saturation' for e in span)
    assert all(e.roll_correction == 0.0 for e in span)  # carried on the SINS
    after = [e for e in out if e.t_end > 2.25]
    assert all(e.accepted for e in after)
    assert max(abs(e.roll_correction) for e in after) < 0.001 * DEG
    assert abs(out[-1].correction * (1.0 + 600e-6) - 1.0) < 1e-6


@pytest.mark.parametrize('friction', [2.0, 2.3])
def test_the_weave_through_a_saturating_platform(friction: float) -> None:
    # config/high_g.yaml in 20 s (50 g weave 8–13 s), over 8 seeds: the saturated
    # intervals are rejected and bridged; the largest roll error after the first
    # correction stays small (measured, median / p95 / worst: 0.10 / 0.19 / 0.22° at
    # friction 2.0; 0.12 / 0.19 / 0.20° at 2.3, where the ground-calibrated platform gyro
    # keeps its dragged 237 °/s out of the roll).
    worst = []
    for seed in range(1, 9):
        run = flight(seed, [*SHORT_WEAVE, f'gimbal_simulator.friction_scale={friction}'], HIGH_G)
        lane = run.lanes['kalman_aided']
        rejected = [e for e in lane.estimates if not e.accepted]
        assert rejected
        assert all(e.reason == 'gimbal_saturation' and e.roll_correction == 0.0
                   for e in rejected)
        worst.append(lane_figures(run)['max_after_first'])
    assert np.percentile(worst, 95) <= 0.5 * DEG


@pytest.fixture(scope='module')
def weave_spans() -> list[dict[str, float]]:
    """The span figures of the short weave (config/high_g.yaml) over seeds 1..8."""
    return [span_figures(flight(seed, SHORT_WEAVE, HIGH_G)) for seed in range(1, 9)]


def test_the_bridge_budget_covers_the_roll_axis_growth_over_a_span(
    weave_spans: list[dict[str, float]],
) -> None:
    # The bridge's budget (SF and bias left × angle and time, the roll gyro's ARW over the
    # time) against what it describes: the lane's roll-axis error growth over each span from
    # the truth (K·Δθ − b̂·dt less the true ∫ω_x). The largest |growth| / budget of each
    # flight within 3. Without the ARW term the worst is 4.6 (docs/aiding.md).
    z = [f['span_axis_z'] for f in weave_spans]
    assert np.max(z) <= 3.0


def test_the_bridge_budget_covers_what_the_filter_sees_over_a_span(
    weave_spans: list[dict[str, float]],
) -> None:
    # The same budget against the lane's roll error growth over each span as the filter saw
    # it (after the GS re-anchor): the largest |growth| / budget of each flight within 3.
    z = [f['span_filter_z'] for f in weave_spans]
    assert np.max(z) <= 3.0


def test_the_aided_budget_names_its_floors() -> None:
    from rollsf_ros.models.budget import BudgetInputs
    from rollsf_ros.models.budget_terms import gs_bias
    from rollsf_ros.report.budget import lane_budget

    spin = 3600.0 * DEG
    budget = lane_budget('kalman_aided', sf_error=600e-6, spin_rate=spin, residual_rate=0.0,
                         period=0.1, first_correction=0.1, duration=60.0)
    floors = budget.corrected.floors
    inputs = BudgetInputs()
    b = gs_bias(inputs.gs_bias_repeatability, inputs.gs_bias_stability)
    # the GS MEMS bias: g·b·t³/6 ≈ 21 m of cross-track error at 60 s
    assert floors['gs_bias'].final_lateral_error_m == pytest.approx(
        9.80665 * b * 60.0**3 / 6.0, rel=0.01)
    assert 20.0 < floors['gs_bias'].final_lateral_error_m < 22.0
    # an ideal platform (ω_n = 0) has no SF term; the first 0.1 s leaves < 0.2 m
    assert floors['gs_sf_residual'].final_roll_error_deg == 0.0
    assert floors['before_first'].final_lateral_error_m < 0.2
    slipping = lane_budget('kalman_aided', sf_error=600e-6, spin_rate=spin,
                           residual_rate=237.0 * DEG, period=0.1, first_correction=0.1,
                           duration=60.0).corrected.floors['gs_sf_residual']
    assert slipping.final_roll_error_deg == pytest.approx(280e-6 * 237.0 * 60.0, rel=1e-6)
    assert lane_budget('paper', sf_error=600e-6, spin_rate=spin, residual_rate=0.0, period=5.0,
                       first_correction=5.0, duration=60.0).corrected.floors == {}


BRIDGED_WEAVE = [  # config/high_g.yaml in 12 s: the 50 g weave from 6 s to 8 s, four peaks
    'imu_simulator.duration_s=12.0',
    'imu_simulator.maneuver_start_s=6.0',
    'imu_simulator.maneuver_duration_s=2.0',
    'rollsf.lanes=[raw, kalman_aided]',
]


@pytest.fixture(scope='module')
def weave_report(tmp_path_factory: pytest.TempPathFactory) -> Report:
    """The report of a short weave flown through the graph (raw and aided lanes)."""
    out = tmp_path_factory.mktemp('weave') / 'bag'
    run = spin_graph(flight_nodes(load_config(HIGH_G, sets=BRIDGED_WEAVE), out))
    assert not run.interrupted
    return build_report(out, published=run.published)


def test_the_report_gives_each_bridged_span_its_budget_beside_what_happened(
    weave_report: Report,
) -> None:
    lane = weave_report.lanes['kalman_aided']
    rejected = [iv for iv in lane.intervals if iv.accepted is False]
    bridges = lane.bridges
    assert len(bridges) == 4  # one span per load peak
    assert sum(b.intervals for b in bridges) == len(rejected)
    before = {round(iv.t_end_s, 6): iv.filter for iv in lane.intervals if iv.accepted}
    for b in bridges:
        duration = b.t_end_s - b.t_start_s
        assert b.reasons == ['gimbal_saturation']
        assert 0.0 < b.saturated_s < duration
        # the angle the roll gyro swept: 3600 °/s and its 600 ppm
        assert b.angle_deg == pytest.approx(3600.0 * duration, rel=1e-3)
        # the budget from the filter's SF and bias 1σ at the span's start, and their
        # correlation: at constant spin only their sum is seen (ρ ≈ −0.99), so the 1σ is a
        # fraction of the two terms' sum; and the ARW's 0.5 °/√h over the span's time
        f = before[round(b.t_start_s, 6)]
        assert b.budget_deg * DEG == pytest.approx(bridge_roll_sigma(
            f['sf_sigma'], f['bias_sigma'], f['sf_bias_correlation'], b.angle_deg * DEG,
            duration, random_walk=BudgetInputs().roll_gyro_random_walk))
        assert b.budget_deg < 0.5 * (b.sf_term_deg + b.bias_term_deg)
        assert b.walk_term_deg == pytest.approx(0.5 / 60.0 * math.sqrt(duration))
        # what happened: as the filter saw it, and from the truth
        assert np.isfinite(b.filter_deg)
        assert np.isfinite(b.truth_deg)
    # in report.json, and in the text beside the budget table, within its width
    doc = json.loads(weave_report.to_json())
    assert doc['lanes']['kalman_aided']['bridges'][0]['budget_deg'] == pytest.approx(
        bridges[0].budget_deg)
    assert doc['lanes']['raw']['bridges'] == []
    text = format_table(weave_report).splitlines()
    head = next(i for i, line in enumerate(text) if 'spans carried on the corrected SINS' in line)
    section = text[head:head + 10]
    assert any(line.lstrip().startswith(f'{bridges[0].t_start_s:.2f}–') for line in section)
    assert any('budget 1σ °' in line and 'truth °' in line for line in section)
    assert max(map(len, section)) <= WIDTH
