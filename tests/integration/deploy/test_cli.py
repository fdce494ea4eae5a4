"""``uuv`` (deploy/cli.py, cli_text.py, cli_bus.py): its pure parts, then the tool as an operator runs it
against the real stack."""

from __future__ import annotations

import queue
import select
import subprocess
import sys
import time

import pytest

from bench.support.harness import ROOT, running, wait_for
from bench.support.missions import write_scenario
from deploy.cli_bus import follow
from deploy.cli_text import (
    EXIT_CANCELLED,
    EXIT_FAILSAFE,
    EXIT_NO_ANSWER,
    EXIT_NO_PATH,
    EXIT_REACHED,
    CliError,
    View,
    parse_points,
    status_table,
)
from protocol.messages import CurrentEstimate, Event, NavState, Plan, Setpoint, Status
from protocol.net import free_port


def ev(kind: str, goal_id: str | None = "g1", level: str = "info", source: str = "planner") -> Event:
    return Event(stamp=1.0, source=source, kind=kind, level=level, message=kind, goal_id=goal_id)


@pytest.mark.parametrize(("events", "code"), [
    ([ev("goal_accepted"), ev("plan_ready"), ev("goal_reached", source="controller")], EXIT_REACHED),
    ([ev("goal_rejected")], EXIT_NO_PATH),
    ([ev("goal_accepted"), ev("no_path")], EXIT_NO_PATH),
    ([ev("goal_accepted"), ev("goal_cancelled")], EXIT_CANCELLED),
    ([ev("goal_accepted"), ev("failsafe", None, "error", "controller")], EXIT_FAILSAFE),
    ([ev("goal_reached", goal_id="other"), ev("failsafe", None, "warning", "controller")], EXIT_NO_ANSWER),
])
def test_follow_ends_with_the_goals_outcome(events, code):
    q: queue.Queue[Event] = queue.Queue()
    for e in events:
        q.put(e)
    printed: list[str] = []
    assert follow(q, "g1", time.monotonic() + 0.3, printed.append) == code
    assert printed  # the operator sees what happened


def test_parse_points():
    assert parse_points(["12,7", "13,7.5"], 2) == [(12.0, 7.0), (13.0, 7.5)]
    assert parse_points(["1", "2", "3", "4"], 2) == [(1.0, 2.0), (3.0, 4.0)]
    assert parse_points(["1", "2", "3"], 3) == [(1.0, 2.0, 3.0)]
    with pytest.raises(CliError, match="do not make positions"):
        parse_points(["1", "2", "3"], 2)


def test_status_table_lists_every_service():
    rows = status_table({"planner", "sim"}, {"planner": Status(stamp=1.0, service="planner", state="idle",
                                                               uptime_s=12.0, details={"goals": 2})})
    assert rows[0].split()[:3] == ["service", "alive", "state"]
    by_name = {r.split()[0]: r.split() for r in rows[1:]}
    assert set(by_name) == {"planner", "estimator", "controller", "sim"}
    assert by_name["planner"][1:3] == ["yes", "idle"] and '{"goals":2}' in rows[3]
    assert by_name["controller"][1] == "no"


def test_status_table_says_how_fresh_each_input_is():
    inputs = {"nav": {"key": "uuv/uuv1/nav", "samples": 1203, "age_s": 0.05},
              "goal": {"key": "uuv/uuv1/goal", "samples": 0, "age_s": None}}
    rows = status_table({"estimator"}, {"estimator": Status(stamp=1.0, service="estimator", state="ok",
                                                            details={"inputs": inputs})})
    i = next(n for n, r in enumerate(rows) if r.startswith("estimator"))
    assert rows[i + 1].split() == ["inputs:", "goal", "never,", "nav", "0.05", "s", "ago", "(1203)"]


def uuv(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "deploy.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_watch_piped_shows_what_the_screen_shows():
    """Not a terminal: one line per refresh with the whole view, each event once on its own line."""
    t = time.mktime((2026, 1, 2, 3, 4, 5, 0, 0, -1))
    view = View(nav=NavState(stamp=t - 0.25, position=(1.0, 2.0, 2.0), velocity=(0.5, 0.0, 0.0), armed=True,
                             mode="GUIDED"),
                plan=Plan(stamp=t, goal_id="g1", waypoints=((1.0, 2.0), (9.0, 2.0)), length=8.0,
                          method="field", speed=1.0),
                setpoint=Setpoint(stamp=t, goal_id="g1", v_desired=(1.0, 0.0), v_current=(0.2, 0.0),
                                  v_plan=(0.8, 0.0), v_sent=(1.0, 0.0), semantics="over_ground",
                                  cross_track=0.12, distance_to_go=7.5),
                current=CurrentEstimate(stamp=t, velocity=(0.2, 0.01), sigma=(0.03, 0.03)))
    view.add_event(ev("plan_ready"))
    view.add_event(ev("failsafe", None, "warning", "controller"))
    first = view.plain("uuv1", t)
    assert first[:2] == [f"{time.strftime('%H:%M:%S', time.localtime(1.0))} event info [planner] "
                         "plan_ready: plan_ready",
                         f"{time.strftime('%H:%M:%S', time.localtime(1.0))} event warning [controller] "
                         "failsafe: failsafe"]
    assert first[2] == (
        "03:04:05 vehicle GUIDED ARMED link ok (0.2 s ago) | position (+1.00, +2.00, +2.00) m velocity "
        "(+0.50, +0.00, +0.00) m/s | plan goal g1 seq 0 (goal), 2 waypoints, 8.0 m | to go 7.50 m "
        "cross-track 0.12 m | setpoint v_d (+1.00, +0.00) v_cur (+0.20, +0.00) v_plan (+0.80, +0.00) m/s | "
        "sent (+1.00, +0.00) m/s (over ground) | current (+0.20, +0.01) m/s ± (+0.03, +0.03)")
    assert len(first) == 3
    assert view.plain("uuv1", t) == first[2:]  # the events once only
    view.add_event(ev("goal_reached", source="controller"))
    assert [line.split(" ", 1)[1] for line in view.plain("uuv1", t)[:-1]] == [
        "event info [controller] goal_reached: goal_reached"]


@pytest.mark.process
def test_no_router_is_one_clear_line():
    r = uuv("status", "--connect", f"tcp/127.0.0.1:{free_port()}", "--timeout", "0.5")
    assert r.returncode == EXIT_NO_ANSWER
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no Zenoh router answered" in lines[0], r.stderr


@pytest.mark.process
def test_bad_goal_is_refused_before_sending():
    r = uuv("goal", "1", "--timeout", "0.5")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "2 or 3 coordinates" in r.stderr


@pytest.mark.sitl
def test_goal_wait_status_watch_map_against_the_stack(tmp_path):
    with running(tmp_path, write_scenario(tmp_path, "cli", current_speed=0.2)) as st:
        ep = ["--connect", st.endpoint]
        r = uuv("goal", "11", "9", "--id", "cli-goal", "--wait", *ep)
        assert r.returncode == EXIT_REACHED, r.stdout + r.stderr
        assert "goal_accepted" in r.stdout and "goal_reached" in r.stdout
        # the recorder hears the event on its own subscription, possibly after the CLI did
        wait_for(lambda: any(e.kind == "goal_reached" and e.goal_id == "cli-goal"
                             for e in st.rec.snapshot("events")), 5, "the recorder's goal_reached")

        r = uuv("goal", "6", "5", "--id", "in-block", "--wait", *ep)  # inside the obstacle block
        assert r.returncode == EXIT_NO_PATH and "goal_rejected" in r.stdout, r.stdout + r.stderr

        # a goal in flight, cancelled: the planner confirms and sends a stop plan; the vehicle holds
        r = uuv("cancel", *ep)
        assert r.returncode == EXIT_NO_PATH and "no goal to cancel" in r.stdout, r.stdout + r.stderr
        st.send_goal([11.0, 2.0], "to-cancel")
        st.wait_event("plan_ready", "to-cancel", timeout=15)
        r = uuv("cancel", "--id", "someone-else", *ep)
        assert r.returncode == EXIT_NO_PATH and "current goal is to-cancel" in r.stdout, r.stdout
        r = uuv("cancel", "--id", "to-cancel", "--reason", "test", *ep)
        assert r.returncode == 0 and "to-cancel cancelled: by the operator: test" in r.stdout, r.stdout
        wait_for(lambda: any(p.goal_id == "to-cancel" and p.reason == "stop"
                             for p in st.rec.snapshot("plans")), 10, "the stop plan")

        r = uuv("status", *ep)
        assert r.returncode == 0, r.stderr
        rows = {line.split()[0]: line.split() for line in r.stdout.splitlines()[1:]}
        assert all(rows[s][1] == "yes" and rows[s][2] != "—" for s in ("planner", "estimator",
                                                                       "controller", "sim")), r.stdout
        # per-topic staleness: the estimator's nav input is fresh (20 Hz), the controller has had a plan
        lines = r.stdout.splitlines()
        after = {lines[i].split()[0]: lines[i + 1] for i in range(1, len(lines) - 1)}
        nav_age = float(after["estimator"].split("nav ")[1].split()[0])
        assert after["estimator"].lstrip().startswith("inputs:") and nav_age < 2.0, r.stdout
        assert "plan never" not in after["controller"] and "plan " in after["controller"], r.stdout

        n = len(st.rec.snapshot("events"))
        r = uuv("map", "add", "2,9", "3,9", *ep)
        assert r.returncode == 0, r.stderr
        wait_for(lambda: any(e.kind == "map_updated" for e in st.rec.snapshot("events")[n:]), 10,
                 "map_updated after uuv map add")

        r = uuv("watch", "--duration", "1.5", "--period", "0.5", *ep)  # piped: plain lines
        assert r.returncode == 0, r.stderr
        lines = [line for line in r.stdout.strip().splitlines() if " event " not in line]
        assert len(lines) >= 2, r.stdout
        assert all(part in line for line in lines[1:] for part in (  # what the screen shows
            "GUIDED", "position", "to go", "cross-track", "setpoint v_d", "current (")), r.stdout


@pytest.mark.sitl
def test_record_a_mission_and_replay_it(tmp_path):
    from deploy.record import read_recording

    path = tmp_path / "mission.mcap"
    with running(tmp_path, write_scenario(tmp_path, "rec", current_speed=0.2)) as st:
        ep = ["--connect", st.endpoint]
        rec = subprocess.Popen([sys.executable, "-m", "deploy.cli", "record", str(path), *ep,
                                "--scenario", str(tmp_path / "rec.toml")], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            n_truth = len(st.rec.snapshot("truth"))
            ready, _, _ = select.select([rec.stderr], [], [], 30)  # it says so once subscribed
            assert ready and "recording" in rec.stderr.readline()
            wait_for(lambda: len(st.rec.snapshot("truth")) > n_truth + 10, 15, "truth while recording")
            r = uuv("goal", "11", "9", "--id", "rec-goal", "--wait", *ep)
            assert r.returncode == EXIT_REACHED, r.stdout + r.stderr
            # the recorder gets goal_reached from the router when uuv does, give or take its
            # scheduling: stopped the moment uuv exits (some 40 ms later), it may not have it yet.
            # A second of the vehicle's truth after the arrival, seen here, has passed it too.
            # Three: the plot's final current error is the estimate's at the recording's end, and the
            # stop at the goal swings the thrust-model estimate for 1-2 s (measured: 0.248 m/s in a
            # 0.2 m/s current 1.8 s before the end of a 1 s recording; 0.147 m/s off once under CI
            # load), then it settles (0.002-0.02 m/s off while cruising)
            reached = st.wait_event("goal_reached", "rec-goal", timeout=10)
            wait_for(lambda: st.rec.snapshot("truth")[-1].stamp > reached.stamp + 3.0, 15,
                     "three seconds of truth after the arrival")
        finally:
            rec.send_signal(subprocess.signal.SIGINT)
            out, err = rec.communicate(timeout=20)
        assert rec.returncode == 0, err
        got = list(read_recording(path))
        kinds = {r.key.rsplit("/", 1)[-1] for r in got}
        assert {"goal", "plan", "nav", "current", "setpoint", "event", "truth"} <= kinds, kinds
        assert any(r.key.endswith("/event") and r.message.kind == "goal_reached" for r in got)
        assert f"{len(got)} messages written" in out
        from mcap.reader import make_reader

        with open(path, "rb") as f:  # the same mission in Foxglove's schemas, for its panels
            summary = make_reader(f).get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert {topics[t] for t in ("/tf", "/uuv1/map", "/uuv1/pose", "/uuv1/truth/pose", "/uuv1/plan/scene",
                                    "/uuv1/current/scene", "/uuv1/log")} == {
            "foxglove.FrameTransforms", "foxglove.Grid", "foxglove.PoseInFrame", "foxglove.SceneUpdate",
            "foxglove.Log"}

        png = tmp_path / "mission.png"
        r = uuv("plot", str(path), "-o", str(png), "--scenario", str(tmp_path / "rec.toml"))
        assert r.returncode == 0, r.stderr
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
        figures = dict(item.rsplit(" ", 1) for item in r.stdout.split(": ", 1)[1].split(", "))
        assert 0.0 < float(figures["max_cross_track"]) < 0.5
        assert float(figures["final_current_error"]) < 0.1

        # replayed under another vehicle id: an observer of that vehicle sees the mission's events
        seen: list[str] = []
        import zenoh

        from protocol import keys
        from protocol.codec import decode
        sub = st.session.declare_subscriber(
            keys.event("replayed"), lambda s: seen.append(decode(Event, bytes(s.payload.to_bytes())).kind))
        try:
            r = uuv("replay", str(path), "--speed", "20", "--as-vehicle", "replayed", *ep)
            assert r.returncode == 0, r.stderr
            wait_for(lambda: "goal_reached" in seen, 10, "the replayed goal_reached")
        finally:
            sub.undeclare()
        del zenoh
