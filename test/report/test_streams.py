"""Honest figures from damaged or short bags (issue 12): streams paired by stamp, lanes and
streams that stop short said so with their end figures left out, per-stream timing.

Each variant is a copy of the shipped paper flight (10 s at 3600 °/s, 1 kHz sensors, lanes
raw and paper) rewritten with the project's own bag writer in a temp dir.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, jazzy_typestore, read_bag, read_raw
from rollsf_ros.cli import main
from rollsf_ros.report import build_report, format_table
from rollsf_ros.report.model import LANE_LEFT_OUT_EXIT
from rollsf_ros.report.table import WIDTH

if TYPE_CHECKING:
    from rollsf_ros.report import Report

PAPER = Path(__file__).resolve().parents[2] / 'bags' / 'paper_3600'
GIMBAL = ('/gimbal/joint_states', '/gimbal/imu', '/gimbal/encoder_angle', '/gimbal/residual_rate')
STAMPED_GIMBAL = GIMBAL[:2]
LATE_NS = 310_000  # 310 µs: the gimbal's stamps late against /imu/data's

# (topic, index in topic, log ns, CDR) -> the message to write, or None to drop it
Edit = Callable[[str, int, int, bytes], 'tuple[int, bytes] | None']


def rewrite(dst: Path, edit: Edit, *, keep_topic: Callable[[str], bool] = lambda t: True) -> Path:
    """A copy of the paper flight with each message passed through ``edit``."""
    raw = read_raw(PAPER)
    index: dict[str, int] = {}
    with BagWriter(dst) as bag:
        for topic, msgtype in raw.types.items():
            if keep_topic(topic):
                bag.add_topic(topic, msgtype, qos.qos_for_topic(topic))
        for topic, log_ns, data in raw.messages:
            if not keep_topic(topic):
                continue
            i = index[topic] = index.get(topic, -1) + 1
            out = edit(topic, i, log_ns, bytes(data))
            if out is not None:
                bag.write(topic, *out)
    return dst


def stamp_ns(topic: str, data: bytes) -> int:
    msg: Any = jazzy_typestore().deserialize_cdr(data, _type(topic))
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _type(topic: str) -> str:
    if topic.endswith('joint_states'):
        return 'sensor_msgs/msg/JointState'
    if topic.endswith('/odom'):
        return 'nav_msgs/msg/Odometry'
    return 'sensor_msgs/msg/Imu'


STAMPED = ('/gimbal/joint_states', '/gimbal/imu', '/paper/sins/odom')


def shifted(topic: str, data: bytes, by_ns: int) -> bytes:
    store = jazzy_typestore()
    msg: Any = store.deserialize_cdr(data, _type(topic))
    ns = stamp_ns(topic, data) + by_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    return bytes(store.serialize_cdr(msg, _type(topic)))


def cut_after(topics: tuple[str, ...], t_s: float) -> Edit:
    """Drop every message of ``topics`` after flight time ``t_s`` (t0 = 0 here): stamped
    ones by their stamp, the unstamped mirrors by their log time."""

    def edit(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes] | None:
        when = stamp_ns(topic, data) if topic in STAMPED else log_ns
        if topic in topics and when > t_s * 1e9 + 1:
            return None
        return log_ns, data

    return edit


def rollsf(*args: str) -> tuple[int, str]:
    """`rollsf ARGS` in this process: exit code and stdout."""
    import io
    from contextlib import redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(list(args))
    return code, buf.getvalue()


@pytest.fixture(scope='module')
def full() -> Report:
    return build_report(PAPER)


@pytest.fixture(scope='module')
def tmp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp('damaged')


# ------------------------------------------------------------------ a: paired by stamp


def test_truth_ending_two_samples_early_leaves_the_true_sf_alone(full: Report, tmp: Path) -> None:
    """/truth/imu two samples short: each stream integrated over its own span was ≈200 ppm
    off (2 ms of 3600 °/s out of 10 s); paired by stamp it is the same SF error."""
    n = 10_001  # /truth/imu messages in the shipped flight
    bag = rewrite(
        tmp / 'truth_short',
        lambda topic, i, log_ns, data: (
            None if topic == '/truth/imu' and i >= n - 2 else (log_ns, data)
        ),
    )
    r = build_report(bag)
    assert r.true_sf_span_s == pytest.approx([0.0, 9.998])
    # The effective SF error of 9.998 s of the same gyro against 10 s: bias wander only.
    assert r.true_sf_error_ppm == pytest.approx(full.true_sf_error_ppm, abs=0.05)
    # A shortfall within two of its own periods is no incomplete stream; the last
    # interval's rate error is still given, from the 99.96 % of it that is paired.
    assert 'incomplete' not in r.streams['/truth/imu']
    assert r.lanes['paper'].rate_error_ppm == pytest.approx(
        full.lanes['paper'].rate_error_ppm, abs=0.05
    )


def test_gimbal_stamps_310us_late_are_measured_and_paired(tmp: Path) -> None:
    """Gimbal stamps 310 µs late: the offset is found, and SINS − GS is still computed by
    interpolation (equal stamps no longer exist): a constant delay at constant spin
    leaves the apparent SF error alone."""

    def late(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes] | None:
        if topic in STAMPED_GIMBAL:
            return log_ns + LATE_NS, shifted(topic, data, LATE_NS)
        return log_ns, data

    r = build_report(rewrite(tmp / 'late', late))
    for topic in STAMPED_GIMBAL:
        assert r.streams[topic]['offset_s'] == pytest.approx(LATE_NS * 1e-9, abs=1e-9), topic
        assert 'incomplete' not in r.streams[topic]
    assert r.streams['/truth/imu']['offset_s'] == 0.0
    imu = r.sins_minus_gs['imu']
    assert imu['excluded_samples'] == 1  # the IMU interval before the gimbal's first stamp
    # The same intervals on the same stamps: the shipped flight less its first IMU sample.
    same = build_report(
        rewrite(
            tmp / 'first_out',
            lambda topic, i, log_ns, data: (
                None if topic == '/imu/data' and i == 0 else (log_ns, data)
            ),
        )
    )
    # The reference is read 1.1° (ω·310 µs) further on at both ends, between quantised
    # encoder readings: ≤ 1 count (0.036°) and the ±20′ error's change over 1.1° (≤ 0.4′
    # per harmonic, 2 harmonics) at each end, over the 36000° swept.
    bound = 2 * (0.036 + 2 * 0.4 / 60) / 36000 * 1e6
    want = same.sins_minus_gs['imu']['apparent_sf_error_ppm']
    assert abs(imu['apparent_sf_error_ppm'] - want) <= bound
    assert r.sins_minus_gs['paper']['final_deg'] == pytest.approx(
        same.sins_minus_gs['paper']['final_deg'], abs=2 * (0.036 + 2 * 0.4 / 60)
    )
    text = format_table(r)
    assert '310' in next(line for line in text.splitlines() if '/gimbal/imu ' in line)


def test_lanes_are_compared_with_a_truth_on_another_rate(full: Report, tmp: Path) -> None:
    """The truth's odometry and roll at 5 Hz against lanes at 10 Hz: the truth is
    interpolated onto every lane stamp (unwrapped roll, position), not only shared ones."""
    bag = rewrite(
        tmp / 'truth_5hz',
        lambda topic, i, log_ns, data: None
        if topic in ('/truth/odom', '/truth/roll') and i % 2
        else (log_ns, data),
    )
    r = build_report(bag)
    assert r.streams['/truth/odom']['rate_hz'] == pytest.approx(5.0)
    for name in ('raw', 'paper'):
        t, _ = r.roll_error_series[name]
        assert len(t) == 100, name  # every 10 Hz output, half of them between truth samples
        lane, whole = r.lanes[name], full.lanes[name]
        assert lane.final_roll_error_deg == pytest.approx(whole.final_roll_error_deg, abs=1e-9)
        # Between samples the truth's roll is linear to the spin's change over 0.2 s.
        assert lane.max_roll_error_after_first_deg == pytest.approx(
            whole.max_roll_error_after_first_deg, abs=1e-3
        )


# ------------------------------------------------------------- a2: own rates and losses

JITTER_NS = 20_000  # 1σ of the gimbal's stamp jitter (config/real_timing.yaml)
IMU_BURST_NS = (2_700_000_000, 2_750_000_000)  # 50 ms: half a turn at 3600 °/s
GIMBAL_BURST_NS = (1_500_000_000, 1_550_000_000)
LOST = 0.001  # of each sensor stream's samples, at random
SWEPT_DEG = 36000.0  # 10 s at 3600 °/s
# What each impairment may move the apparent SF error by, ppm of the 36000° swept. A
# hole left out instead of bridged drops the GS error at one of its ends: a 50 ms burst
# is half a turn, up to 2·20′ = 0.67° of the encoder's periodic error, 18.5 ppm.
ALLOWED_PPM = {
    # both ends read 1.1° (ω·310 µs) further on: ≤ 1 count and the ±20′ error's change
    # over 1.1° at each end (the bound of the 310 µs test above)
    'late': 2 * (0.036 + 2 * 0.4 / 60) / SWEPT_DEG * 1e6,
    # each end's reading moved by ω·20 µs = 0.072° (1σ): 3σ of the two ends' difference
    'jitter': 3 * math.sqrt(2) * 3600 * JITTER_NS * 1e-9 / SWEPT_DEG * 1e6,
    # the same angles, read in between (the platform is still: a 500 Hz average of a
    # rate of 0.04 °/s changes its angle by far less than a count)
    'encoder_2khz': 0.5,
    'gyro_500hz': 0.5,
    # the bridges: the lost samples' rates on a straight line (see the lane check below)
    'imu_losses': 0.5,
    'gimbal_losses': 0.5,
}
IMPAIRMENTS = tuple(ALLOWED_PPM)


def impaired(dst: Path, what: frozenset[str]) -> Path:
    """The paper flight as separate electronics record it, with only the ``what`` of
    config/real_timing.yaml: ``late`` (the gimbal's stamps 310 µs late), ``jitter`` (20 µs
    on them), ``encoder_2khz``, ``gyro_500hz`` (averaging its own 2 ms), ``imu_losses`` and
    ``gimbal_losses`` (0.1 % lost at random and a 50 ms burst). The encoder reading is
    wrapped to (−π, π], as a real encoder gives it, so that a burst (half a turn) is
    ambiguous to unwrap by the nearest turn. The lanes' outputs stay as recorded, from
    every IMU sample.
    """
    raw = read_raw(PAPER)
    store = jazzy_typestore()
    rng = np.random.default_rng(7)
    index: dict[str, int] = {}
    prev: dict[str, float] = {}
    late_ns = LATE_NS if 'late' in what else 0
    with BagWriter(dst) as bag:
        for topic, msgtype in raw.types.items():
            bag.add_topic(topic, msgtype, qos.qos_for_topic(topic))
        for topic, log_ns, data in raw.messages:
            i = index[topic] = index.get(topic, -1) + 1
            if topic not in ('/imu/data', *STAMPED_GIMBAL):
                bag.write(topic, log_ns, bytes(data))
                continue
            msg: Any = store.deserialize_cdr(data, raw.types[topic])
            ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            out = [(ns, msg)]
            if topic == '/gimbal/imu' and 'gyro_500hz' in what:
                rate = float(msg.angular_velocity.x)
                before = prev.get(topic, rate)
                prev[topic] = rate
                if i % 2:
                    continue  # every other sample: a 500 Hz gyro, averaging its 2 ms
                msg.angular_velocity.x = 0.5 * (rate + before)
            if topic == '/gimbal/joint_states':
                position = float(msg.position[0])
                if 'encoder_2khz' in what and topic in prev:
                    mid: Any = store.deserialize_cdr(data, raw.types[topic])
                    mid.position = np.array([0.5 * (prev[topic] + position)])
                    out.insert(0, (ns - 500_000, mid))
                prev[topic] = position
            imu = topic == '/imu/data'
            burst = IMU_BURST_NS if imu else GIMBAL_BURST_NS
            for when, m in out:
                lost = rng.random() < LOST or burst[0] <= when < burst[1]
                if lost and ('imu_losses' if imu else 'gimbal_losses') in what:
                    continue
                stamp = when
                if not imu:
                    jitter = round(rng.normal(0.0, JITTER_NS)) if 'jitter' in what else 0
                    # a board's clock reads no time before its epoch (the flight's t0 = 0):
                    # a ROS stamp before 1970 is refused as a broken clock (bag/screen)
                    stamp = max(stamp + late_ns + jitter, 0)
                if topic == '/gimbal/joint_states':
                    m.position = np.array([math.remainder(float(m.position[0]), 2 * math.pi)])
                m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
                # received in stamp order: the log time late too, without the jitter
                bag.write(topic, log_ns + (0 if imu else late_ns),
                          bytes(store.serialize_cdr(m, raw.types[topic])))
    return dst


def bridge_miss(bag: Path) -> float:
    """The roll the IMU bridge misses in ``bag``, rad: Σ (ω − its bridged value)·dt over the
    samples lost from the shipped flight, which the recorded lanes did integrate (a live
    run's lanes bridge them the same way, as in bags/real_timing)."""
    whole = read_bag(PAPER, ['/imu/data'])['/imu/data']
    kept = read_bag(bag, ['/imu/data'])['/imu/data']
    lost = ~np.isin(whole['stamp_ns'], kept['stamp_ns'])
    if not lost.any():
        return 0.0
    ns, rate = whole['stamp_ns'], whole['angular_velocity'][:, 0]
    bridged = np.interp(ns[lost], kept['stamp_ns'], kept['angular_velocity'][:, 0])
    return float(np.sum(rate[lost] - bridged) * 1e-3)


@pytest.mark.parametrize('what', [*IMPAIRMENTS, 'all'])
def test_sins_minus_gs_on_streams_with_their_own_rates_offsets_and_losses(
    full: Report, tmp: Path, what: str
) -> None:
    """SINS − GS on a flight whose streams have their own rates, offsets and losses.

    The apparent SF error stays the shipped flight's, and the raw lane's difference the raw
    roll gyro's, because the holes are bridged (the IMU's as the lanes bridge them, the
    encoder unwrapped against the SINS), not left out. Before that, the IMU's and the
    gimbal's losses moved the apparent SF error by 9 and 12 ppm here, and the lanes'
    difference by the whole 10 Hz output steps that held a hole (0.2° each).
    """
    chosen = frozenset(IMPAIRMENTS if what == 'all' else (what,))
    bag = impaired(tmp / f'impaired_{what}', chosen)
    r = build_report(bag)
    imu, shipped = r.sins_minus_gs['imu'], full.sins_minus_gs['imu']
    allowed = sum(ALLOWED_PPM[w] for w in chosen)
    # The same flight (the true SF error is over the IMU samples kept: the bias's share).
    assert r.true_sf_error_ppm == pytest.approx(full.true_sf_error_ppm, abs=0.1)
    assert imu['apparent_sf_error_ppm'] == pytest.approx(
        shipped['apparent_sf_error_ppm'], abs=allowed
    )
    # Against the truth: the shipped flight's own GS error (the encoder's at both ends,
    # 1.4 ppm) and the impairments'.
    own = abs(shipped['apparent_sf_error_ppm'] - full.true_sf_error_ppm)
    assert imu['apparent_sf_error_ppm'] == pytest.approx(r.true_sf_error_ppm, abs=own + allowed)
    assert imu['span_s'][1] == pytest.approx(10.0, abs=1e-3)
    assert 'incomplete' not in imu
    if 'imu_losses' in chosen:
        assert imu['bridged_samples'] >= 50  # the burst at least, bridged, not left out
    # At most the first interval (before a late gimbal's first stamp) is left out.
    assert imu['excluded_samples'] <= 1
    # The raw lane integrated the same samples: its difference is the raw gyro's, but for
    # what the bridge misses of the lost ones, to the strapdown's roll against ∫ω_x
    # (1e-4° on the shipped flight).
    miss = bridge_miss(bag) / (math.pi / 180)
    assert abs(miss) < ALLOWED_PPM['imu_losses'] * 1e-6 * SWEPT_DEG  # within its allowance
    assert r.sins_minus_gs['raw']['final_deg'] == pytest.approx(imu['final_deg'] + miss,
                                                                abs=0.002)
    # The paper lane against the GS: as on the shipped flight, to the same allowances.
    assert r.sins_minus_gs['paper']['final_deg'] == pytest.approx(
        full.sins_minus_gs['paper']['final_deg'], abs=allowed * 1e-6 * SWEPT_DEG + 0.002
    )


def test_a_gimbal_hole_too_long_to_bridge_is_left_out_and_said(full: Report, tmp: Path) -> None:
    """A 150 ms hole in both gimbal streams, past the estimator's 0.1 s bridge: the GS
    reference is not known there (the platform's angle over it is not), so its intervals
    are left out and counted, for the raw gyro and the lanes alike."""
    hole = (4_000_000_000, 4_150_000_000)
    bag = rewrite(
        tmp / 'gimbal_hole',
        lambda topic, i, log_ns, data: None
        if topic in STAMPED_GIMBAL and hole[0] <= stamp_ns(topic, data) < hole[1]
        else (log_ns, data),
    )
    r = build_report(bag)
    imu = r.sins_minus_gs['imu']
    # the IMU intervals from the last reading before the hole to the first after it
    assert imu['excluded_samples'] == 151
    assert imu['bridged_samples'] == 0
    # Leaving the hole out drops the encoder's ±20′ error at one of its ends (2·20′ at
    # most) on top of the flight's own (1.4 ppm of the truth), over the 36000° swept.
    own = abs(full.sins_minus_gs['imu']['apparent_sf_error_ppm'] - full.true_sf_error_ppm)
    bound = own + 2 * 20 / 60 / SWEPT_DEG * 1e6
    assert imu['apparent_sf_error_ppm'] == pytest.approx(r.true_sf_error_ppm, abs=bound)
    assert r.sins_minus_gs['raw']['final_deg'] == pytest.approx(imu['final_deg'], abs=0.002)
    text = format_table(r).replace('\n  ', ' ')
    assert '151 IMU intervals left out: GS reference not known there' in text


# ------------------------------------------------------------------ b: stops short


@pytest.fixture(scope='module')
def gimbal_cut(tmp: Path) -> Path:
    """The gimbal streams stop at 0.5 s of the 10 s flight (the gimbal was killed)."""
    return rewrite(tmp / 'gimbal_cut', cut_after(GIMBAL, 0.5))


def test_gimbal_stopped_early_is_said_and_its_figures_left_out(gimbal_cut: Path) -> None:
    r = build_report(gimbal_cut)
    for topic in STAMPED_GIMBAL:
        cut = r.streams[topic]['incomplete']
        assert cut['reason'] == 'ends at 0.500 s of a 10.000 s flight', topic
        assert cut['span'] == pytest.approx([0.0, 0.5])
        assert cut['missing_samples'] == 9500
    imu = r.sins_minus_gs['imu']
    assert math.isnan(imu['final_deg'])
    assert math.isnan(imu['apparent_sf_error_ppm'])
    assert imu['incomplete']['reason'].startswith('/gimbal/joint_states ends at 0.500 s')
    for lane in ('raw', 'paper'):
        assert math.isnan(r.sins_minus_gs[lane]['final_deg']), lane
    # Neither interval is covered by the gimbal (the first only to 0.5 s of its 5 s): no
    # mean ω_n over a tenth of it given as the interval's, and no eq. (7) from it.
    for iv in r.lanes['paper'].intervals:
        assert math.isnan(iv.residual_rate_dps), iv.index
        assert math.isnan(iv.eq7_corrected_ppm), iv.index
    assert 'paper*' not in format_table(r)  # the lanes themselves flew to the end
    text = format_table(r)
    assert 'INCOMPLETE stream /gimbal/imu: ends at 0.500 s of a 10.000 s flight' in text
    assert 'INCOMPLETE SINS − GS (raw roll gyro)' in text
    assert 'SINS − GS roll at the end: raw roll gyro —°' in text


def test_gimbal_stopped_early_in_report_json(gimbal_cut: Path, tmp: Path) -> None:
    code, out = rollsf('report', str(gimbal_cut), '--out', str(tmp / 'gimbal_cut_out'))
    assert code == 0  # every lane is there: nothing left out
    doc = json.loads((tmp / 'gimbal_cut_out' / 'report.json').read_text())
    assert doc['sins_minus_gs']['imu']['final_deg'] is None
    assert doc['sins_minus_gs']['imu']['incomplete']['span'] == pytest.approx([0.0, 0.5])
    assert doc['streams']['/gimbal/imu']['incomplete']['span'] == pytest.approx([0.0, 0.5])
    assert doc['flight_s'] == pytest.approx([0.0, 10.0])
    assert 'INCOMPLETE' in out


@pytest.fixture(scope='module')
def lane_frozen(tmp: Path) -> Path:
    """The paper lane froze at 2.0 s and the gimbal streams end at 0.03 s (issue 12)."""
    return rewrite(
        tmp / 'lane_frozen',
        lambda topic, i, log_ns, data: (
            cut_after(('/paper/sins/odom', '/paper/sins/roll'), 2.0)(topic, i, log_ns, data)
            and cut_after(GIMBAL, 0.03)(topic, i, log_ns, data)
        ),
    )


def test_a_frozen_lane_is_not_judged_at_its_last_sample(full: Report, lane_frozen: Path) -> None:
    r = build_report(lane_frozen)
    paper = r.lanes['paper']
    assert paper.span_s == pytest.approx([0.1, 2.0])
    assert paper.incomplete is not None
    assert paper.incomplete['reason'] == '/paper/sins/odom ends at 2.000 s of a 10.000 s flight'
    for name in (
        'final_roll_error_deg',
        'drift_removed_pct',
        'residual_sf_error_ppm',
        'rate_error_ppm',
        'final_lateral_error_m',
    ):
        assert math.isnan(getattr(paper, name)), name
    # The raw lane flew the whole flight: its figures stand, as in the complete bag.
    raw = r.lanes['raw']
    assert raw.incomplete is None
    assert raw.final_roll_error_deg == full.lanes['raw'].final_roll_error_deg
    assert raw.drift_removed_pct == 0.0
    # No SINS − GS value for the stopped gimbal, nor a "stamp gaps: none" without saying it.
    assert math.isnan(r.sins_minus_gs['imu']['final_deg'])
    text = format_table(r)
    assert 'INCOMPLETE lane paper: /paper/sins/odom ends at 2.000 s of a 10.000 s flight' in text
    assert 'INCOMPLETE stream /gimbal/imu: ends at 0.030 s of a 10.000 s flight' in text
    row = next(line for line in text.splitlines() if line.startswith('paper '))
    assert '49.9' not in row  # the drift removed it would claim at its own last sample
    doc = json.loads(r.to_json())
    assert doc['lanes']['paper']['final_roll_error_deg'] is None
    assert doc['lanes']['paper']['incomplete']['span'] == pytest.approx([0.1, 2.0])


def test_a_lane_that_produced_nothing_is_left_out_with_exit_3(tmp: Path) -> None:
    bag = rewrite(
        tmp / 'lane_empty',
        lambda topic, i, log_ns, data: (
            None if topic.startswith('/paper/sins/') else (log_ns, data)
        ),
    )
    r = build_report(bag)
    assert set(r.lanes) == {'raw'}
    assert r.left_out == {'paper': 'produced nothing: /paper/sins/odom has no message'}
    assert r.exit_code == LANE_LEFT_OUT_EXIT == 3
    code, out = rollsf('report', str(bag), '--out', str(tmp / 'lane_empty_out'))
    assert code == 3
    assert 'LEFT OUT lane paper: produced nothing' in out
    doc = json.loads((tmp / 'lane_empty_out' / 'report.json').read_text())
    assert doc['left_out'] == {'paper': 'produced nothing: /paper/sins/odom has no message'}


# ------------------------------------------------------------------ c: timing


def test_stream_timing_of_the_shipped_flight(full: Report) -> None:
    imu = full.streams['/imu/data']
    assert imu['count'] == 10_000
    assert imu['span_s'] == pytest.approx([0.001, 10.0])
    assert imu['rate_hz'] == pytest.approx(1000.0)
    assert imu['jitter_s'] == 0.0
    assert imu['gaps']['count'] == 0
    assert full.streams['/raw/sins/odom']['rate_hz'] == pytest.approx(10.0)
    for topic in ('/gimbal/joint_states', '/gimbal/imu', '/truth/imu'):
        assert full.streams[topic]['offset_s'] == 0.0, topic
    assert full.flight_s == pytest.approx([0.0, 10.0])
    assert not any('incomplete' in s for s in full.streams.values())


def test_jitter_and_an_offset_near_half_a_period(tmp: Path) -> None:
    """Jitter of −50/0/+50 µs about a 490 µs offset, 5 samples lost: the offset's median
    is taken about its circular mean, so the wrap at ±P/2 (here at 510 µs) does not split
    it; the jitter is the std of the steps; the loss is one gap of 5 samples."""

    def edit(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes] | None:
        if topic == '/gimbal/imu' and 3000 <= i < 3005:
            return None  # lost samples
        if topic == '/gimbal/imu':
            by = 490_000 + (-50_000, 0, 50_000)[i % 3]
            return log_ns, shifted(topic, data, by)  # log order kept: many share a log time
        return log_ns, data

    r = build_report(rewrite(tmp / 'jitter', edit))
    s = r.streams['/gimbal/imu']
    assert abs(s['offset_s']) == pytest.approx(490e-6, abs=1e-6)  # ±P/2 are the same
    # steps of 1050, 1050, 900 µs: std √((50² + 50² + 100²)/3) µs (the gap left out)
    assert s['jitter_s'] == pytest.approx(math.sqrt((50**2 + 50**2 + 100**2) / 3) * 1e-6, rel=1e-2)
    assert (s['gaps']['count'], s['gaps']['missing_samples']) == (1, 5)
    assert s['count'] == 10_001 - 5
    assert r.gaps['/gimbal/imu'] == s['gaps']  # one function: the old gaps field is its


def test_report_text_fits_the_width(full: Report, gimbal_cut: Path) -> None:
    for r in (full, build_report(gimbal_cut), build_report(PAPER.parent / 'gimbal_friction')):
        text = format_table(r)
        too_wide = [line for line in text.splitlines() if len(line) > WIDTH]
        assert not too_wide, too_wide
    text = format_table(full)
    # A 10 s flight: no 60 s or 120 s column, and 10 s is its end (one column).
    assert 'roll 60 s' not in text
    assert 'roll 10 s' not in text
    assert 'roll end °' in text


def test_reading_a_bag_for_the_report_does_not_load_rclpy() -> None:
    import subprocess

    code = (
        'import sys, pathlib; import rollsf_ros.report as r; '
        f'r.build_report(pathlib.Path({str(PAPER)!r})); print("rclpy" in sys.modules)'
    )
    out = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == 'False'



def test_stream_timing_a_block_at_a_time_is_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    """Gaps, offsets and steps formed block by block: the entries of one pass, to the bit."""
    from rollsf_ros.bag import TopicData
    from rollsf_ros.estimation import timebase
    from rollsf_ros.report import streams

    rng = np.random.default_rng(4)
    imu = np.cumsum(rng.choice([1_000_000, 1_000_000, 2_000_000], 3000)).astype(np.int64)
    gimbal = imu[::2] + 310_000 + rng.integers(-20_000, 20_000, imu[::2].size)
    repeats = np.repeat(imu[::10], 2)  # a topic that repeats its stamps

    def topic(name: str, ns: np.ndarray) -> TopicData:
        return TopicData(name, 'sensor_msgs/msg/Imu', ns, {'stamp_ns': ns})

    data = {'/imu/data': topic('/imu/data', imu), '/gimbal/imu': topic('/gimbal/imu', gimbal),
            '/x/sins/odom': topic('/x/sins/odom', repeats)}
    flight = (int(imu[0]) - 10_000_000, int(imu[-1]) + 10_000_000)
    whole = streams.stream_timing(data, imu[0] * 1e-9, flight)
    monkeypatch.setattr(streams, 'BLOCK', 97)
    monkeypatch.setattr(timebase, 'BLOCK', 89)
    assert json.dumps(streams.stream_timing(data, imu[0] * 1e-9, flight)) == json.dumps(whole)
    assert whole['/gimbal/imu']['offset_s'] != 0.0


def test_grid_offset_counts_only_the_stamps_within_the_grid() -> None:
    """Stamps beyond the grid at either end are left out, in one run (a view) or not."""
    from rollsf_ros.report.streams import grid_offset

    rng = np.random.default_rng(7)
    grid = np.arange(1000, dtype=np.int64) * 1_000_000
    stamps = np.arange(-50, 1050, dtype=np.int64) * 1_000_000 + 310_000
    stamps += rng.integers(-20_000, 20_000, stamps.size)
    inside = stamps[(stamps >= -500_000) & (stamps <= grid[-1] + 500_000)]
    assert inside.size < stamps.size
    assert grid_offset(stamps, grid) == grid_offset(inside, grid)
    assert grid_offset(rng.permutation(stamps), grid) == pytest.approx(
        grid_offset(inside, grid), abs=1e-12)
    assert math.isnan(grid_offset(stamps[:10], grid[500:]))
