"""`rollsf montecarlo`: reproducible statistics, seeds, metrics, pool and Dask, CLI errors."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from rollsf_ros.cli import main
from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.models.units import DEG, G0, PPM
from rollsf_ros.montecarlo.metrics import (
    METRICS,
    flight_metrics,
    roll_consistency,
    sf_residual,
    track_frame_errors,
)
from rollsf_ros.montecarlo.result import FlightStore, MonteCarloResult, StoredFlights
from rollsf_ros.montecarlo.runners import LOCAL_CLUSTER, run_montecarlo, simulate_flight
from rollsf_ros.montecarlo.statistics import statistics, summarize
from rollsf_ros.montecarlo.tasks import FlightTask, flight_config, flight_draws, flight_tasks
from rollsf_ros.montecarlo.text import describe_flight
from rollsf_ros.run_config import RunConfig, load_config

SHORT = ['imu_simulator.duration_s=2.0']
"""2 s flights: the whole chain, every lane, in a few ms each."""
HAVE_DASK = importlib.util.find_spec('distributed') is not None


@pytest.fixture(scope='module')
def short_config() -> RunConfig:
    return load_config(None, SHORT)


def _doc(result: MonteCarloResult) -> dict:
    """The JSON document as a reader sees it (floats through text and back)."""
    return json.loads(result.to_json())


def test_pool_cli_matches_in_process_for_the_same_seed(
    tmp_path: Path, short_config: RunConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    # A 5-run smoke test of the CLI on a 2-worker process pool, against 1 worker in-process.
    out = tmp_path / 'mc'
    argv = [
        'montecarlo',
        '--runs',
        '5',
        '--workers',
        '2',
        '--seed',
        '7',
        '--out',
        str(out),
        '--no-progress',
        *(a for s in SHORT for a in ('--set', s)),
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    for lane in short_config.lanes:
        assert f'\n{lane} ' in text
    assert 'process-pool, 2 workers' in text
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        'hist_drift_left_pct.png',
        'hist_lateral_error_m.png',
        'hist_max_roll_error_after_first_deg.png',
        'hist_roll_error_deg.png',
        'hist_sf_residual_ppm.png',
        'hist_vertical_error_m.png',
        'montecarlo.json',
    ]
    pooled = json.loads((out / 'montecarlo.json').read_text(encoding='utf-8'))
    assert pooled['execution']['scheduler'] == 'process-pool'
    local = _doc(run_montecarlo(short_config, runs=5, seed=7, workers=1))
    assert local['execution']['scheduler'] == 'in-process'
    # Bit-identical: same seeds → same draws → same arithmetic in any process, any order.
    assert pooled['summary'] == local['summary']
    assert pooled['flights'] == local['flights']
    assert [f['index'] for f in pooled['flights']] == list(range(5))
    assert pooled['config']['sets'] == SHORT
    assert set(pooled['summary']) == set(short_config.lanes)


def test_different_seed_different_statistics(short_config: RunConfig) -> None:
    a = run_montecarlo(short_config, runs=3, seed=7, workers=1).summary
    b = run_montecarlo(short_config, runs=3, seed=8, workers=1).summary
    for lane in short_config.lanes:
        for m in METRICS:
            if lane == 'raw' and m.key == 'drift_left_pct':
                continue  # 100 % by definition: the raw lane is the reference
            assert a[lane][m.key]['mean'] != b[lane][m.key]['mean'], (lane, m.key)


def test_every_configured_lane_is_summarised() -> None:
    # The lanes come from the configuration through simulate_offline: no list in montecarlo.
    config = load_config(None, [*SHORT, 'rollsf.lanes=[paper_exact, raw, paper]'])
    result = run_montecarlo(config, runs=2, seed=1, workers=1)
    assert list(result.summary) == ['paper_exact', 'raw', 'paper']
    assert all(set(f['lanes']) == set(config.lanes) for f in result.flights)
    doc = _doc(result)
    assert doc['draws_summary']['roll_gyro_sf_error_ppm']['n'] == 2


def test_flight_i_does_not_depend_on_the_number_of_flights(short_config: RunConfig) -> None:
    # SeedSequence(s).spawn(n)[i] is the same child for every n > i.
    three = run_montecarlo(short_config, runs=3, seed=11, workers=1).flights
    five = run_montecarlo(short_config, runs=5, seed=11, workers=1).flights
    assert three == five[:3]
    child = np.random.SeedSequence(11).spawn(5)[4]
    draws = flight_draws(FlightTask(short_config, 4, child, 'drawn'))
    assert (five[4]['imu_seed'], five[4]['gimbal_seed']) == (draws.imu_seed, draws.gimbal_seed)
    assert five[4]['roll_gyro_sf_error_ppm'] == draws.roll_gyro_sf_error_ppm


def test_roll_gyro_sf_drawn_from_its_1_sigma(short_config: RunConfig) -> None:
    n = 400
    tasks = flight_tasks(short_config, n, seed=3, sf_mode='drawn')
    draws = [flight_draws(t) for t in tasks]
    sf = np.array([d.roll_gyro_sf_error_ppm for d in draws])
    # σ of a sample σ is σ/√(2n) = 3.5 %; of the mean σ/√n = 30 ppm: both bounds ≈ 3.4 of those.
    assert abs(np.std(sf, ddof=1) / 600.0 - 1.0) < 0.12
    assert abs(np.mean(sf)) < 102.0
    # Distinct node seeds per flight (2³¹ values: a collision among 400 has p ≈ 4e-5).
    assert len({d.imu_seed for d in draws}) == n
    assert len({d.gimbal_seed for d in draws}) == n
    assert all(0 <= d.imu_seed < 2**31 and 0 <= d.gimbal_seed < 2**31 for d in draws)
    fixed = [flight_draws(t) for t in flight_tasks(short_config, 5, 3, 'fixed')]
    assert {d.roll_gyro_sf_error_ppm for d in fixed} == {600.0}


def test_row_reproduces_as_a_single_run(short_config: RunConfig) -> None:
    # The row's `reproduce` overrides fly the same flight through load_config (as `rollsf run`).
    row = run_montecarlo(short_config, runs=2, seed=5, workers=1).flights[1]
    sets = [s for s in row['reproduce'].split() if s != '--set']
    run = simulate_offline(load_config(None, [*SHORT, *sets]))
    assert flight_metrics(run, 5.0) == row['lanes']


def test_metrics_closed_form_perfect_imu() -> None:
    # Perfect IMU with a fixed 600 ppm roll-gyro SF, constant gravity, level cruise at
    # 3600 °/s: the raw lane's roll error grows as a·t (a = Δ1·ω) and the gravity reaction,
    # rotated by a·t about the track, gives lateral −g·(a t − sin a t)/a² (to the right of
    # the track for a positive roll error) and vertical −g·(t²/2 − (1 − cos a t)/a²).
    config = load_config(
        None,
        [
            *SHORT,
            'imu_simulator.imu_model=perfect',
            'imu_simulator.alignment=perfect',  # the closed form starts from the truth
            'imu_simulator.gravity_model=constant',
            'sins_integrator.gravity_model=constant',
            'rollsf.lanes=[raw]',
        ],
    )
    result = run_montecarlo(config, runs=2, sf_mode='fixed', workers=1)
    t, a = 2.0, 600.0 * PPM * 3600.0 * DEG
    for row in result.flights:
        raw = row['lanes']['raw']
        # Exact rotation-vector attitude of a pure spin: only rounding (1e-9 of 4.32°).
        assert raw['roll_error_deg'] == pytest.approx(a * t / DEG, rel=1e-9)
        # Perfect IMU: Σ measured = (1 + Δ1)·Σ true up to float64 sums (1e-6 ppm).
        assert raw['sf_residual_ppm'] == pytest.approx(600.0, abs=1e-6)
        # 1 ms strapdown steps against the continuous closed form: measured 4e-7 relative.
        assert raw['lateral_error_m'] == pytest.approx(
            -G0 * (a * t - math.sin(a * t)) / a**2, rel=1e-5
        )
        vertical = -G0 * (t**2 / 2.0 - (1.0 - math.cos(a * t)) / a**2)
        assert raw['vertical_error_m'] == pytest.approx(vertical, rel=1e-4)
    # The raw lane does not use the gimbal: both flights have the same figures exactly.
    assert result.flights[0]['lanes'] == result.flights[1]['lanes']
    assert result.summary['raw']['roll_error_deg']['std'] == 0.0


def test_track_frame_is_along_cross_up() -> None:
    # Truth flying north-east; the lane is 3 m ahead, 2 m left and 1 m up of it.
    u = np.array([1.0, 1.0]) / math.sqrt(2.0)
    left = np.array([-u[1], u[0]])
    pos = np.array([[0.0, 0.0, 0.0], [10.0, 10.0, 0.0]])
    truth = SimpleNamespace(pos_n=pos, vel_n=np.array([[7.0, 7.0, 0.0]] * 2))
    nav_pos = pos.copy()
    nav_pos[-1, :2] += 3.0 * u + 2.0 * left
    nav_pos[-1, 2] += 1.0
    nav = SimpleNamespace(pos_n=nav_pos)
    along, lateral, up = track_frame_errors(truth, nav)  # type: ignore[arg-type]
    assert (along, lateral, up) == pytest.approx((3.0, 2.0, 1.0), abs=1e-12)
    # Hovering: the displacement since t0 gives the track.
    truth.vel_n = np.zeros((2, 3))
    assert track_frame_errors(truth, nav) == pytest.approx((3.0, 2.0, 1.0), abs=1e-12)  # type: ignore[arg-type]


def test_sf_residual_of_a_lane_with_a_bias() -> None:
    # A lane that removes a roll-rate bias b with the exact K leaves −b/ω over the window
    # (perfect IMU: the measured rate is exactly (1 + Δ1)·ω, so nothing else is left).
    config = load_config(None, [*SHORT, 'imu_simulator.imu_model=perfect', 'rollsf.lanes=[raw]'])
    run = simulate_offline(config)
    n = run.vehicle.truth.t.shape[0]
    omega = 3600.0 * DEG
    b = 1e-4 * omega
    lane = SimpleNamespace(
        name='biased',
        correction=np.full(n, 1.0 / (1.0 + 600.0 * PPM)),
        bias=np.full(n, b),
        navigation=run.lanes['raw'].navigation,
    )
    # Rounding of the K·Δθ sums over 1000 samples: 1e-9 of the 100 ppm expected.
    assert sf_residual(run, lane, 1.0) == pytest.approx(-1e-4, rel=1e-6)  # type: ignore[arg-type]
    lane.bias = np.zeros(n)
    assert abs(sf_residual(run, lane, 1.0)) < 1e-12  # type: ignore[arg-type]


def test_statistics() -> None:
    s = statistics([1.0, -3.0, math.nan, 2.0])
    assert s['n'] == 3
    assert s['nonfinite'] == 1
    assert s['mean'] == pytest.approx(0.0)
    assert s['std'] == pytest.approx(math.sqrt(7.0))
    assert s['max_abs'] == 3.0
    assert s['p95_abs'] == pytest.approx(np.percentile([1.0, 3.0, 2.0], 95.0))


@pytest.mark.parametrize(
    'args',
    [
        ['--runs', '0'],
        ['--runs', 'many'],
        ['--workers', '0'],
        ['--seed', '-1'],
        ['--sf-mode', 'random'],
        ['--set', 'imu_simulator.duration_s=-1.0'],
        ['--set', 'rollsf.lanes=[raw, bogus]'],
        ['--set', 'no_such_node.x=1'],
        ['--dask', '--scheduler', 'tcp://127.0.0.1:1'],
        ['--config', '/nonexistent/flight.yaml'],
    ],
)
def test_bad_arguments_one_line_exit_2(
    args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'mc'
    assert main(['montecarlo', *args, '--out', str(out), '--no-progress']) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith('rollsf: error: ')
    assert not out.exists()


def test_existing_out_folder_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['montecarlo', '--runs', '1', '--out', str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1
    assert 'already exists' in err


def test_model_rejection_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 12000 °/s is beyond the SIIMU02's ±9000 °/s: every flight is rejected by the IMU model.
    out = tmp_path / 'mc'
    argv = [
        'montecarlo',
        '--runs',
        '2',
        '--workers',
        '1',
        '--out',
        str(out),
        '--set',
        'imu_simulator.spin_rate_dps=12000.0',
        *(a for s in SHORT for a in ('--set', s)),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1
    assert 'flight 0:' in err
    assert 'spin_rate_dps' in err
    assert not out.exists()


@pytest.mark.skipif(HAVE_DASK, reason='Dask is installed: the error path cannot be shown')
def test_dask_missing_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'mc'
    assert main(['montecarlo', '--runs', '2', '--dask', '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1
    assert 'Dask is not installed' in err
    assert not out.exists()


@pytest.mark.skipif(not HAVE_DASK, reason='Dask not installed (pip install -e ".[dask]")')
def test_dask_local_cluster_matches_in_process(short_config: RunConfig) -> None:
    dask = run_montecarlo(short_config, runs=4, seed=9, workers=2, scheduler=LOCAL_CLUSTER)
    assert dask.scheduler == 'dask-local'
    local = run_montecarlo(short_config, runs=4, seed=9, workers=1)
    assert _doc(dask)['summary'] == _doc(local)['summary']
    assert _doc(dask)['flights'] == _doc(local)['flights']


def test_two_lanes_of_one_method_each_with_its_period() -> None:
    lanes = [*SHORT, 'rollsf.lanes=[raw, paper, paper_half]',
             '/paper_half/sf_corrector.method=paper', '/paper_half/sf_corrector.period_s=0.5']
    config = load_config(None, lanes)
    assert describe_flight(config).endswith('Δt = 0.5, 5 s')
    result = run_montecarlo(config, runs=1, seed=1, workers=1)
    (row,) = result.flights
    run = simulate_offline(flight_config(config, flight_draws(
        flight_tasks(config, 1, 1, 'drawn')[0])))
    # every lane's residual over the longest period: the 0.5 s lane beside the 5 s ones
    assert flight_metrics(run, {'raw': 5.0, 'paper': 5.0, 'paper_half': 0.5}) == row['lanes']
    half = run.lanes['paper_half']
    assert row['lanes']['paper_half']['sf_residual_ppm'] == sf_residual(run, half, 5.0) / PPM
    assert half.corrected
    assert not run.lanes['raw'].corrected
    assert len(run.lanes['paper_half'].estimates) == 4
    assert _doc(result)['config']['lane_parameters']['paper_half']['sf_corrector'][
        'period_s'] == 0.5


def test_roll_consistency_credits_what_a_step_limit_held_back() -> None:
    # The filter runs on the raw streams, so a tighter step limit changes only how much of
    # each correction the lane takes now: the pooled z, which takes out the part held back
    # (the filter knows it), is the same; the lane's raw error over σ is not.
    def flight(step_deg: float) -> tuple[list[float], list[float]]:
        # a perfect start: the alignment's roll 1σ (0.115°) would swamp the held-back part
        config = load_config(sets=['imu_simulator.duration_s=3.0', 'rollsf.lanes=[kalman_aided]',
                                   'imu_simulator.alignment=perfect',
                                   f'sf_corrector.max_roll_step_deg={step_deg}'])
        run = simulate_offline(config)
        lane = run.lanes['kalman_aided']
        z = roll_consistency(run, lane)
        assert z
        err = lane.navigation.roll - run.vehicle.truth.roll
        t = run.vehicle.truth.t
        raw = [float(err[i]) / e.roll_sigma for e in lane.estimates if e.accepted
               and (i := int(np.searchsorted(t, e.t_end, side='right'))) < len(t)]
        assert len(raw) == len(z)
        return z, raw

    free, free_raw = flight(360.0)
    held, held_raw = flight(0.002)
    assert np.allclose(held, free, atol=0.05)
    assert np.max(np.abs(np.array(held_raw) - np.array(free_raw))) > 1.0


def test_flights_streamed_to_disk_give_the_same_document(
    tmp_path: Path, short_config: RunConfig,
) -> None:
    # 3 lanes, one of them aided (roll consistency): the rows go to a file as they come
    held = run_montecarlo(short_config, runs=5, seed=3, workers=1)
    stored = run_montecarlo(short_config, runs=5, seed=3, workers=2,
                            store=tmp_path / 'flights.jsonl')
    assert isinstance(stored.flights, StoredFlights)
    assert len(stored.flights) == 5
    assert not (tmp_path / 'flights.jsonl.z').exists()
    a, b = _doc(held), _doc(stored)
    for key in ('summary', 'headline', 'draws_summary', 'flights'):
        assert a[key] == b[key], key
    assert 'consistency' in b['summary']['kalman_aided']
    # written streamed, the file is the document's text, byte for byte
    for result in (held, stored):
        path = tmp_path / 'montecarlo.json'
        result.write_json(path)
        assert path.read_text(encoding='utf-8') == result.to_json() + '\n'
    assert [f['index'] for f in stored.flights[1:3]] == [1, 2]


def test_the_store_writes_rows_in_index_order_whatever_order_they_come_in(
    tmp_path: Path, short_config: RunConfig,
) -> None:
    rows = [simulate_flight(t) for t in flight_tasks(short_config, 4, 11)]
    store = FlightStore(tmp_path / 'f.jsonl')
    for i in (2, 0, 3, 1):
        store.add(rows[i])
        assert store.count == {2: 0, 0: 1, 3: 1, 1: 4}[i]  # written once contiguous
    store.close()
    assert [f['index'] for f in store.flights()] == [0, 1, 2, 3]
    assert store.summary() == summarize(rows, list(rows[0]['lanes']))
