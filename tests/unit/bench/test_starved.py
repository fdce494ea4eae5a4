"""The pure helpers of bench/bench_starved.py: MAVLink frame ids in a datagram, interval statistics over
measurement windows, the met / missed verdict, a trial's rows (not judged on too few setpoints) and the cpu
cgroup of /proc/PID/cgroup."""

from __future__ import annotations

import math

import pytest

from bench import report
from bench.bench_starved import Trial, cpu_cgroup, interval_stats, mavlink_msgids, trial_rows, verdict
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link


def frame(msg: ml_link.Message) -> bytes:
    return ml_link.Codec(255, 190).encode(msg)


def test_msgids_of_back_to_back_frames_v2_and_v1():
    sp = frame(ml_comp.velocity_setpoint(1, 1, (0.5, 0.0, 0.0)))
    hb = frame(ml_comp.ground_station_heartbeat())
    assert mavlink_msgids(sp) == [84]
    assert mavlink_msgids(hb + sp + hb) == [0, 84, 0]
    v1 = bytes([0xFE, 2, 0, 1, 1, 84, 0, 0, 0xAA, 0xBB])  # 6 header bytes, 2 payload, 2 checksum
    assert mavlink_msgids(v1 + v1) == [84, 84]
    signed = ml_link.Codec(255, 190, signing_key=bytes(range(32))).encode(
        ml_comp.velocity_setpoint(1, 1, (0.5, 0.0, 0.0)))
    assert signed[2] & 0x01 and mavlink_msgids(signed + hb) == [84, 0]


@pytest.mark.parametrize("data", [b"", b"\x00" * 20, b"garbage!!!"])
def test_msgids_of_no_frame(data):
    assert mavlink_msgids(data) == []


def test_a_truncated_frame_is_not_counted():
    sp = frame(ml_comp.velocity_setpoint(1, 1, (0.5, 0.0, 0.0)))
    assert mavlink_msgids(sp + sp[:-1]) == [84]


def test_intervals_inside_windows_only_and_the_gap_counts_the_edges():
    stamps = [0.00, 0.05, 0.10, 0.25, 0.30, 5.0, 10.02, 10.07]
    s = interval_stats(stamps, [(0.0, 0.31), (10.0, 10.2)])
    assert s.count == 7
    assert s.p50_ms == pytest.approx(50.0)
    assert s.max_ms == pytest.approx(150.0)  # 0.10 -> 0.25; 0.30 -> 10.02 spans two windows: not an interval
    assert s.gap_ms == pytest.approx(150.0)
    assert s.rate_hz == pytest.approx(7 / 0.51)  # the count over the windows' length
    assert s.seconds == pytest.approx(0.51)
    tail = interval_stats([0.0, 0.05], [(0.0, 0.5)])
    assert tail.gap_ms == pytest.approx(450.0)  # a stream that stopped shows its gap


def test_intervals_without_two_stamps():
    s = interval_stats([1.0], [(0.0, 2.0)])
    assert math.isnan(s.p99_ms) and s.rate_hz == pytest.approx(0.5) and s.gap_ms == pytest.approx(1000.0)


def test_verdict():
    assert verdict(59.9, 60) == "met" and verdict(60.1, 60) == "missed"
    assert verdict(20.0, 19.5, upper=False) == "met" and verdict(19.0, 19.5, upper=False) == "missed"


def test_cpu_cgroup():
    assert cpu_cgroup("4:memory:/x\n2:cpuacct:/\n1:cpu:/uuv-starved-1\n0::/") == "/uuv-starved-1"
    assert cpu_cgroup("3:cpu,cpuacct:/a/b\n") == "/a/b"
    assert cpu_cgroup("0::/\n") is None


def test_a_trial_with_too_few_setpoints_is_not_judged():
    tr = Trial("no quota", quota=False, solve_s=[0.05], planning_ms=[20.0],
               cpu={"controller": 1.0, "planner": 2.0})
    few = interval_stats([10.0, 10.0028, 10.02], [(9.99, 10.05)])  # two intervals, one a plan's own step
    many = interval_stats([10.0 + 0.05 * i for i in range(40)], [(9.99, 11.99)])
    for iv, judged in ((few, False), (many, True)):
        rows = {r.what: r for r in trial_rows(tr, iv, iv, iv)}
        rate = rows["no quota: setpoint rate at the vehicle during the solves"]
        p99 = rows["no quota: setpoint interval at the vehicle, p99"]
        if judged:
            assert rate.measured == pytest.approx(20.0) and report.verdict(rate) == "met"
            assert p99.measured == pytest.approx(50.0) and report.verdict(p99) == "met"
        else:
            assert rate.measured == p99.measured == "too few setpoints (3 in 0.1 s)"
            assert report.verdict(rate) == report.verdict(p99) == ""  # no met / missed either way
            assert "not judged" in rate.note and "not judged" in p99.note


def test_the_rate_is_the_count_over_the_windows_not_one_over_the_mean_interval():
    # a 20 Hz stream whose ticks came late and in pairs (a 98 ms gap, then two 2 ms apart): 20 a second
    stamps = sorted(t for k in range(10) for t in (0.1 * k, 0.1 * k + 0.002))
    iv = interval_stats(stamps, [(0.0, 0.499), (0.5, 0.999)])
    assert iv.count == 20 and iv.rate_hz == pytest.approx(20.0, rel=1e-2)
    assert 1e3 / iv.mean_ms == pytest.approx(22.4, abs=0.1)  # 1 / the mean interval: 9 in 0.402 s a window
