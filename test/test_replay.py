"""`rollsf replay`: a recorded flight through the lanes again reproduces the live run.

A live run and its replay, the same parameters: every K to 1e-9 (they are bit-identical by
design: everything downstream of the sensors computes from stamps), the lanes' roll to
1e-6 rad. The shipped flights in `bags/` replay to the report.json beside them.
"""

from __future__ import annotations

import json
import math
import shlex
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, read_bag, read_raw
from rollsf_ros.commands import run_replay
from rollsf_ros.flight.prelaunch import (
    aligned_initial_state,
    corrector_prelaunch_parameters,
    initial_state_parameters,
)
from rollsf_ros.graph import flight_nodes, replay_nodes
from rollsf_ros.models.units import ARCMIN, DEG, PPM
from rollsf_ros.replay import inspect_flight
from rollsf_ros.report import build_report
from rollsf_ros.run_config import load_config
from rollsf_ros.runner import spin_graph
from rollsf_ros.topics import ESTIMATOR_INPUTS, run_topics

if TYPE_CHECKING:
    from rollsf_ros.runner import GraphRun

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / 'bags'
DURATION_S = 12.0
K_TOLERANCE = 1e-9  # the bound; a replay is bit-identical by design
ROLL_TOLERANCE_RAD = 1e-6  # the issue's bound on the lanes' roll
SHIPPED_LIMIT_BYTES = 5_000_000  # the issue: small enough for git, ≤ 5 MB together

COMMON = [
    '--set',
    'imu_simulator.output_rate_hz=10.0',
    '--set',
    'gimbal_simulator.output_rate_hz=10.0',
    '--set',
    'sins_integrator.output_rate_hz=10.0',
    '--set',
    'rollsf.lanes=[raw,paper]',
]
SPIN_DECAY = [
    '--set',
    'imu_simulator.profile=spin_decay',
    '--set',
    'imu_simulator.spin_rate_dps=5400.0',
]
FLIGHTS: dict[str, list[str]] = {
    'paper_3600': ['--duration', '10', *COMMON],
    'spin_decay_15_5hz': [
        '--duration',
        '9',
        *SPIN_DECAY,
        '--set',
        'imu_simulator.spin_rate_end_dps=1800.0',
        '--set',
        'sf_corrector.period_s=2.0',
        *COMMON,
    ],
    'gimbal_friction': [
        '--duration',
        '7',
        *SPIN_DECAY,
        '--set',
        'imu_simulator.spin_rate_end_dps=2880.0',
        '--set',
        'gimbal_simulator.friction_scale=1.9',
        '--set',
        'sf_corrector.period_s=2.0',
        *COMMON,
    ],
    'real_timing': [
        '--config',
        'config/real_timing.yaml',
        '--duration',
        '2.8',
        '--set',
        'imu_simulator.burst_start_s=2.1',
        '--set',
        'gimbal_simulator.burst_start_s=1.0',
        '--set',
        'sf_corrector.period_s=1.4',
        *COMMON,
    ],
}
"""The shipped flights and the `rollsf run` arguments that made them (bags/README.md)."""


def sets(args: list[str]) -> list[str]:
    """The --set values of a command line."""
    return [args[i + 1] for i, a in enumerate(args) if a == '--set']


def config_file(args: list[str]) -> Path | None:
    """The --config file of a command line (None: the embedded default)."""
    return next((ROOT / args[i + 1] for i, a in enumerate(args) if a == '--config'), None)


@pytest.fixture(scope='module')
def live(tmp_path_factory: pytest.TempPathFactory) -> tuple[GraphRun, Path]:
    """A live run of the default configuration (every lane), recorded."""
    out = tmp_path_factory.mktemp('live') / 'bag'
    config = load_config(sets=[f'imu_simulator.duration_s={DURATION_S}'])
    return spin_graph(flight_nodes(config, out)), out


@pytest.fixture(scope='module')
def replayed(
    live: tuple[GraphRun, Path], tmp_path_factory: pytest.TempPathFactory
) -> tuple[GraphRun, Path]:
    _, bag = live
    out = tmp_path_factory.mktemp('replay') / 'bag'
    config = load_config(sets=[f'imu_simulator.duration_s={DURATION_S}'])
    return spin_graph(replay_nodes(config, bag, out, inspect_flight(bag))), out


def lanes_of(data: dict[str, Any]) -> list[str]:
    return sorted(t.split('/')[1] for t in data if t.endswith('/sins/odom'))


def test_replay_reproduces_every_k_and_the_roll(
    live: tuple[GraphRun, Path], replayed: tuple[GraphRun, Path]
) -> None:
    (live_run, live_bag), (run, bag) = live, replayed
    assert not run.interrupted
    a, b = read_bag(live_bag), read_bag(bag)
    lanes = lanes_of(a)
    assert lanes == lanes_of(b)
    assert len(lanes) >= 2
    corrected = 0
    for lane in lanes:
        for topic in (t for t in a if t.startswith(f'/{lane}/sf/')):
            ka, kb = a[topic]['data'], b[topic]['data']
            assert len(ka) == len(kb) == live_run.published[topic], topic
            assert np.max(np.abs(ka - kb), initial=0.0) <= K_TOLERANCE, topic
            corrected += topic.endswith('/sf/correction') and len(ka) > 0
        oa, ob = a[f'/{lane}/sins/odom'], b[f'/{lane}/sins/odom']
        ra, rb = a[f'/{lane}/sins/roll']['data'], b[f'/{lane}/sins/roll']['data']
        assert np.array_equal(oa['stamp_ns'], ob['stamp_ns']), lane
        assert np.max(np.abs(ra - rb)) <= ROLL_TOLERANCE_RAD, lane
        assert np.max(np.abs(oa['position'] - ob['position'])) < 1e-3, lane  # 1 mm in 12 s
    assert corrected >= 1
    # The report: same roll error per lane, to the same bound.
    ra_, rb_ = build_report(live_bag), build_report(bag, published=run.published)
    assert rb_.lost_messages == 0
    for lane, report in ra_.lanes.items():
        other = rb_.lanes[lane]
        assert abs(report.final_roll_error_deg - other.final_roll_error_deg) * DEG <= (
            ROLL_TOLERANCE_RAD
        )
        assert report.final_correction == pytest.approx(other.final_correction, abs=K_TOLERANCE)


def test_replay_bag_has_the_layout_of_a_live_run(
    live: tuple[GraphRun, Path], replayed: tuple[GraphRun, Path]
) -> None:
    (_, live_bag), (run, bag) = live, replayed
    a, b = read_bag(live_bag), read_bag(bag)
    assert {t: d.msgtype for t, d in b.items()} == {t: d.msgtype for t, d in a.items()}
    config = load_config()
    assert set(b) == set(run_topics(config.lanes))
    for topic in a:
        if topic not in ('/clock', '/diagnostics'):  # the player has its own /clock pace
            assert len(b[topic]) == len(a[topic]), topic
    # The sensor streams are the recorded bytes: same stamps, same values.
    for topic in ESTIMATOR_INPUTS:
        assert np.array_equal(a[topic]['stamp_ns'], b[topic]['stamp_ns']), topic
    assert np.array_equal(a['/imu/data']['angular_velocity'], b['/imu/data']['angular_velocity'])
    # Stamps, not arrival, decide: the replay ran at another pace than the live run.
    assert run.real_time_factor > 0


def test_initial_state_is_the_live_runs_aligned_state(live: tuple[GraphRun, Path]) -> None:
    """The lanes start where the live run's did: its alignment on the launcher (said on
    /diagnostics), not the truth, and the correctors get its priors."""
    _, bag = live
    flight = inspect_flight(bag)
    config = load_config(sets=[f'imu_simulator.duration_s={DURATION_S}'])
    imu = config.imu_simulator
    want = aligned_initial_state(imu)
    assert want['initial_attitude'] != initial_state_parameters(imu)['initial_attitude']
    priors = corrector_prelaunch_parameters(imu, config.gimbal_simulator)
    assert {k: flight.initial_state[k] for k in priors} == priors
    got = flight.initial_state
    assert flight.has_truth
    assert got['initial_time'] == want['initial_time'] == flight.t0_ns * 1e-9
    for key in ('initial_attitude', 'initial_velocity', 'initial_position'):
        # velocity: body twist rotated back to ENU, a few ulp of 250 m/s
        assert np.allclose(got[key], want[key], rtol=0, atol=1e-12), key
    assert got['initial_roll'] == pytest.approx(want['initial_roll'], abs=1e-15)


def test_another_correction_period(live: tuple[GraphRun, Path], tmp_path: Path) -> None:
    """The use case: re-run a recorded flight with another Δt."""
    _, bag = live
    period = 3.0
    config = load_config(sets=[f'sf_corrector.period_s={period}', 'rollsf.lanes=[raw, paper]'])
    out = tmp_path / 'bag'
    run = spin_graph(replay_nodes(config, bag, out, inspect_flight(bag)))
    report = build_report(out, published=run.published)
    ks = [iv.correction for iv in report.lanes['paper'].intervals]
    assert len(ks) == round(DURATION_S / period)
    target = 1.0 / (1.0 + report.true_sf_error_ppm * PPM)
    # The encoder's ±20′ error at both ends of an interval sweeping 3600 °/s · 3 s (eq. 7),
    # plus 5 ppm for the platform gyro and the bias.
    bound = 2.0 * 20.0 * ARCMIN / (3600.0 * DEG * period) + 5.0 * PPM
    assert all(abs(k - target) < bound for k in ks), (ks, target, bound)


def test_flight_without_truth_replays_to_the_same_k(
    live: tuple[GraphRun, Path], tmp_path: Path
) -> None:
    """A real vehicle's bag: only the three sensor streams, log time = receive time."""
    _, bag = live
    real = tmp_path / 'real'
    raw = read_raw(bag, list(ESTIMATOR_INPUTS))
    with BagWriter(real) as writer:
        for topic, msgtype in raw.types.items():
            writer.add_topic(topic, msgtype, qos.SENSOR_STREAM)
        for topic, log_ns, data in raw.messages:
            writer.write(topic, log_ns + 150_000, data)
    flight = inspect_flight(real)
    assert not flight.has_truth
    assert flight.initial_state == {'initial_time': flight.t0_ns * 1e-9,
                                    'initial_time_ns': flight.t0_ns}
    out = tmp_path / 'out'
    config = load_config(sets=['rollsf.lanes=[raw, paper]'])
    assert run_replay(config, real, out, progress=False) == 0
    report = json.loads((out / 'report.json').read_text())
    assert report['truth'] is False
    assert report['lost_messages'] == 0
    live_k = read_bag(bag, ['/paper/sf/correction'])['/paper/sf/correction']['data']
    got = [iv['correction'] for iv in report['lanes']['paper']['intervals']]
    assert got == pytest.approx(list(live_k), abs=K_TOLERANCE)
    assert report['sins_minus_gs']['imu']['apparent_sf_error_ppm'] == pytest.approx(600.0, abs=43)
    assert (out / 'sins_minus_gs.png').is_file()
    assert not (out / 'roll_error.png').exists()  # no truth, no roll error


def test_flight_stamped_with_wall_clock_time_replays_to_the_same_k(
    live: tuple[GraphRun, Path], tmp_path: Path
) -> None:
    """`ros2 bag record` on a vehicle stamps with epoch time (≈1.7e9 s): a float in s holds
    that only to ≈0.2 µs, 240 ppm of a 1 ms sample, so time must stay integer ns or relative."""
    _, bag = live
    epoch = tmp_path / 'epoch'
    offset_s = 1_765_000_000
    raw = read_raw(bag, list(ESTIMATOR_INPUTS))
    with BagWriter(epoch) as writer:
        for topic, msgtype in raw.types.items():
            writer.add_topic(topic, msgtype, qos.SENSOR_STREAM)
        for topic, log_ns, data in raw.messages:
            shifted = bytearray(data)  # header stamp: int32 sec after the 4-byte CDR header
            sec = int.from_bytes(shifted[4:8], 'little', signed=True) + offset_s
            shifted[4:8] = sec.to_bytes(4, 'little', signed=True)
            writer.write(topic, log_ns + offset_s * 1_000_000_000, bytes(shifted))
    out = tmp_path / 'out'
    config = load_config(sets=['rollsf.lanes=[raw, paper]'])
    assert run_replay(config, epoch, out, progress=False) == 0
    report = json.loads((out / 'report.json').read_text())
    live_k = read_bag(bag, ['/paper/sf/correction'])['/paper/sf/correction']['data']
    got = [iv['correction'] for iv in report['lanes']['paper']['intervals']]
    assert got == pytest.approx(list(live_k), abs=K_TOLERANCE)
    ends = [iv['t_end_s'] for iv in report['lanes']['paper']['intervals']]
    assert ends == pytest.approx([5.0 * (i + 1) for i in range(len(ends))])
    # flight time, not a wall-clock stamp less t0 (once −1.765e9 s)
    starts = [iv['t_start_s'] for iv in report['lanes']['paper']['intervals']]
    assert starts == pytest.approx([5.0 * i for i in range(len(starts))])


# ----------------------------------------------------------------------- shipped flights


def test_shipped_flights_are_small_and_documented() -> None:
    total = sum(
        f.stat().st_size for name in FLIGHTS for f in (BAGS / name).iterdir() if f.suffix != '.png'
    )  # plots are not shipped (.gitignore)
    assert total <= SHIPPED_LIMIT_BYTES, total
    readme = (BAGS / 'README.md').read_text(encoding='utf-8')
    for name, args in FLIGHTS.items():
        command = shlex.join(['rollsf', 'run', *args, '--out', f'bags/{name}'])
        assert command in readme, command
        for part in ('metadata.yaml', f'{name}.mcap', 'report.json'):
            assert (BAGS / name / part).is_file(), (name, part)


def _close(a: Any, b: Any, tol: float) -> bool:
    """Equal numbers within tol; None (NaN in report.json) equals None."""
    if a is None or b is None:
        return a is b
    return math.isclose(float(a), float(b), rel_tol=0.0, abs_tol=tol)


@pytest.mark.parametrize('name', sorted(FLIGHTS))
def test_shipped_flight_replays_to_its_report(name: str, tmp_path: Path) -> None:
    shipped = json.loads((BAGS / name / 'report.json').read_text())
    config = load_config(config_file(FLIGHTS[name]), sets=sets(FLIGHTS[name]))
    out = tmp_path / 'replay'
    assert run_replay(config, BAGS / name, out, progress=False) == 0
    got = json.loads((out / 'report.json').read_text())
    assert got['lost_messages'] == 0
    assert set(got['lanes']) == set(shipped['lanes'])
    roll_tol_deg = ROLL_TOLERANCE_RAD / DEG
    assert _close(got['true_sf_error_ppm'], shipped['true_sf_error_ppm'], 1e-9)
    for lane, want in shipped['lanes'].items():
        have = got['lanes'][lane]
        assert _close(have['final_correction'], want['final_correction'], K_TOLERANCE), lane
        assert [iv['accepted'] for iv in have['intervals']] == [
            iv['accepted'] for iv in want['intervals']
        ], lane
        for a, b in zip(have['intervals'], want['intervals'], strict=True):
            assert _close(a['correction'], b['correction'], K_TOLERANCE), (lane, a, b)
            assert a['reason'] == b['reason'], (lane, a, b)
        assert _close(have['final_roll_error_deg'], want['final_roll_error_deg'], roll_tol_deg)
        assert have['roll_error_deg'].keys() == want['roll_error_deg'].keys()
        for t, v in want['roll_error_deg'].items():
            assert _close(have['roll_error_deg'][t], v, roll_tol_deg), (lane, t)
    assert _close(
        got['sins_minus_gs']['imu']['final_deg'],
        shipped['sins_minus_gs']['imu']['final_deg'],
        1e-9,
    )
    assert got['saturation']['samples'] == shipped['saturation']['samples']


def test_shipped_flights_show_what_the_readme_says() -> None:
    """The physics each flight is shipped for (bags/README.md)."""
    paper = json.loads((BAGS / 'paper_3600' / 'report.json').read_text())
    sf = paper['true_sf_error_ppm'] * PPM
    assert sf == pytest.approx(600e-6, rel=0.02)  # SIIMU02: 600 ppm, and a little bias
    # Raw lane: Δ1·ω·t (eq. 4) at 10 s (Table 2: 21.6° for 600 ppm); 1 % for coning and
    # the platform-free SINS's own errors.
    assert paper['lanes']['raw']['roll_error_deg']['10'] == pytest.approx(sf * 3600 * 10, rel=0.01)
    # Paper lane: the roll error stays at what the first 5 s accumulated (no roll reset).
    assert paper['lanes']['paper']['final_roll_error_deg'] == pytest.approx(
        sf * 3600 * 5, rel=0.01
    )
    decay = json.loads((BAGS / 'spin_decay_15_5hz' / 'report.json').read_text())
    assert decay['mean_spin_rate_dps'] == pytest.approx(3600.0, rel=1e-3)  # 5400 → 1800 °/s
    assert all(iv['accepted'] for iv in decay['lanes']['paper']['intervals'])
    friction = json.loads((BAGS / 'gimbal_friction' / 'report.json').read_text())
    intervals = friction['lanes']['paper']['intervals']
    assert intervals[0]['accepted'] is False
    assert intervals[0]['reason'] == 'gimbal_saturation'
    assert all(iv['accepted'] for iv in intervals[1:])
    assert friction['saturation']['samples'] > 0
    assert friction['saturation']['span_count'] == 1


def _same(a: Any, b: Any, where: str = '') -> None:
    """a equals b where both have a value: dict keys in both, lists item by item."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in a.keys() & b.keys():
            _same(a[key], b[key], f'{where}.{key}')
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f'{where}[{i}]')
    elif isinstance(a, float) or isinstance(b, float):
        assert a is not None, where
        assert b is not None, where
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), (where, a, b)
    else:
        assert a == b, (where, a, b)


def test_rollsf_report_of_a_shipped_bag_is_its_report(tmp_path: Path) -> None:
    """`rollsf report` computes from the bag alone what `rollsf run` reported.

    Fields added to the report since the flight was recorded are not compared.
    """
    name = 'gimbal_friction'
    bag = tmp_path / name
    shutil.copytree(BAGS / name, bag)
    shipped = json.loads((bag / 'report.json').read_text())
    report = json.loads(build_report(bag).to_json())
    assert report['lost_messages'] is None  # a bag alone: nothing was published
    for doc in (shipped, report):
        doc.pop('lost_messages')
        doc.pop('bag')
        for counts in doc['message_counts'].values():
            counts.pop('published')
    assert report.keys() >= shipped.keys()
    _same(report, shipped)
