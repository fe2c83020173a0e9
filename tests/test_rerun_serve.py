"""``--rerun serve``: rerun's gRPC server and web viewer on 127.0.0.1, checked as a user would.

The served stream is read back by rerun's own client (``rerun URL --save F``, the
viewer binary of rerun-sdk) and ``rerun.chunk.RrdReader``: every entity under
``robots/<id>/``, on the documented timelines. The web viewer is loaded in a
real headless browser (tests/browser.py: Debian's chromium) and its screenshot
must show the viewer drawn; where no browser is installed the test says so by
name and skips that part only, after the read-back. Ports are the test's own
(never 9876/9090 nor the rendezvous 7448 of a user's demo).
"""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
import zenoh

import browser
from shared import keys
from shared.discovery import wait_for_subscriber
from shared.messages import Direction, HoldReason, Phase, SupervisorState, Telemetry
from shared.proc import ChildProcess, free_port, stairpilot_argv
from shared.rerun_log import rerun_executable
from shared.wire import encode

pytestmark = pytest.mark.live

WEB_URL = re.compile(r"web viewer (http://127\.0\.0\.1:\d+/\?url=\S+)")
GRPC_URL = re.compile(r"served at (rerun\+http://127\.0\.0\.1:\d+/proxy)")


def listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def only_on_loopback(port: int) -> bool:
    """Nobody listens on ``port`` of any address but 127.0.0.1 (``ss``, where there is one)."""
    out = subprocess.run(["ss", "-ltnH", f"sport = :{port}"], capture_output=True, text=True)
    if out.returncode != 0:
        return True  # no ss here: the bind address is checked by the code's own bind test
    addresses = [line.split()[3].rsplit(":", 1)[0] for line in out.stdout.splitlines() if line.strip()]
    return bool(addresses) and all(a == "127.0.0.1" for a in addresses)


def read_back(rrd: Path) -> dict[str, dict]:
    """entity -> {"static": bool, "timelines": set of timeline names, "rows": n} of an .rrd file."""
    from rerun.chunk import RrdReader

    out: dict[str, dict] = {}
    for chunk in RrdReader(str(rrd)).stream():
        batch = chunk.to_record_batch()
        e = out.setdefault(str(chunk.entity_path), {"static": False, "timelines": set(), "rows": 0,
                                                     "times": {}})
        if chunk.is_static:
            e["static"] = True
            continue
        e["rows"] += batch.num_rows
        for name in ("robot_time", "sim_time", "wall_clock"):
            if name in batch.schema.names:
                e["timelines"].add(name)
                values = [v for v in batch.column(name).cast("int64").to_pylist() if v is not None]
                lo, hi = e["times"].get(name, (min(values), max(values)))
                e["times"][name] = (min(lo, *values), max(hi, *values))
    return out


def saver(grpc: str, rrd: Path, log_dir: Path) -> ChildProcess:
    """rerun's own client on the served stream, saving what it receives until the server goes
    (a context manager: started on entry, stopped by its id on exit)."""
    exe = rerun_executable()
    assert exe is not None, "rerun-sdk's viewer binary"
    # the CLI hosts a gRPC server of its own too: on loopback and a free port, never a user's 9876
    return ChildProcess([exe, grpc, "--bind", "127.0.0.1", "--port", str(free_port()), "--save", str(rrd)],
                        name="saver", log_dir=log_dir)


def wait_exit(child: ChildProcess, timeout_s: float) -> int | None:
    deadline = time.monotonic() + timeout_s
    while child.running and time.monotonic() < deadline:
        time.sleep(0.05)
    return child.returncode


def look_in_a_browser(web_url: str, png: Path) -> Path | None:
    """The viewer's screenshot (checked drawn), or None when no browser is installed."""
    if browser.chromium() is None:
        return None
    run = browser.screenshot(web_url, png)
    print(f"screenshot of {web_url}: {png}")
    assert png.is_file() and png.stat().st_size > 20_000, run.stderr[-2000:]
    # the viewer drew its (light) UI with the recording in it: not the dark loading screen, not blank
    assert browser.light_fraction(png) > 0.3, png
    assert browser.distinct_colours(png) > 50, png
    return png


def test_a_simulator_served_on_loopback_is_seen_in_a_browser_and_read_back(tmp_path, zenoh_port):
    grpc_port, web_port = free_port(), free_port()
    rid = "serve-1"
    sim = ChildProcess(stairpilot_argv("sim", "--stairs", "paper-30-200", "--robot-id", rid,
                                       "--zenoh-port", str(zenoh_port), "--rerun", f"serve={grpc_port}:{web_port}"),
                       name="sim", log_dir=tmp_path)
    rrd = tmp_path / "served.rrd"
    with sim:
        sim.wait_for_line(r"ready", 60.0)
        ready = sim.stderr_text()
        web_url, grpc = WEB_URL.search(ready)[1], GRPC_URL.search(ready)[1]
        assert grpc == f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        assert web_url == f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy"
        assert only_on_loopback(grpc_port) and only_on_loopback(web_port)
        with saver(grpc, rrd, tmp_path) as client:
            png = look_in_a_browser(web_url, tmp_path / "sim-web-viewer.png")
            if png is None:
                time.sleep(3.0)  # some stream to read back
            assert sim.stop() == 0  # SIGTERM: the server goes, the saver writes its file and ends
            assert wait_exit(client, 20.0) is not None
    assert not listening(grpc_port) and not listening(web_port)  # the web viewer went with the simulator
    data = read_back(rrd)
    root = f"/robots/{rid}"
    assert {f"{root}/stairs", f"{root}/truth/body/main_track"} <= {e for e, v in data.items() if v["static"]}
    for leaf in ("truth/pitch_deg", "truth/body", "truth/body/front_flipper", "truth/contacts"):
        assert data[f"{root}/{leaf}"]["timelines"] == {"robot_time", "sim_time", "wall_clock"}, leaf
    assert all(e.startswith(root) or e == "/__properties" for e in data), sorted(data)
    if png is None:
        pytest.skip(browser.NOT_INSTALLED + "; the served stream was read back")


def telemetry(seq: int, rid: str) -> Telemetry:
    return Telemetry(robot_id=rid, seq=seq, stamp_s=100.0 + 0.02 * seq, phase=Phase.IDLE, direction=None,
                     armed=False, manual=False, pitch_rad=0.01, roll_rad=0.0, heading_error_rad=None,
                     flipper_front_rad=0.0, flipper_rear_rad=0.0, flipper_front_ref_rad=0.0,
                     flipper_rear_ref_rad=0.0, track_left_mps=0.0, track_right_mps=0.0, distance_m=0.0,
                     steps_passed=0, supervisor=SupervisorState.OK, hold_reason=HoldReason.NONE, controller="",
                     link_age_s=0.003)


def test_the_monitor_serves_what_it_hears_on_robot_time_and_wall_clock(tmp_path, zenoh_sessions, zenoh_port):
    grpc_port, web_port = free_port(), free_port()
    rid = "mon-serve"
    robot_side = zenoh_sessions(listen_port=zenoh_port)
    mon = ChildProcess(stairpilot_argv("monitor", "--zenoh-port", str(zenoh_port), "--robot-id", rid,
                                       "--rerun", f"serve={grpc_port}:{web_port}"), name="monitor", log_dir=tmp_path)
    rrd = tmp_path / "monitor.rrd"
    with mon:
        mon.wait_for_line(r"monitor: ready", 60.0)
        grpc = GRPC_URL.search(mon.stderr_text())[1]
        assert WEB_URL.search(mon.stderr_text())
        assert wait_for_subscriber(robot_side, keys.telemetry(rid), 10.0)
        with saver(grpc, rrd, tmp_path) as client:
            time.sleep(1.0)
            pub = robot_side.declare_publisher(keys.telemetry(rid), congestion_control=zenoh.CongestionControl.BLOCK)
            for i in range(100):
                pub.put(encode(telemetry(i, rid)))
            mon.wait_until(lambda: re.search(rf"^{rid}  (link|STALE) .* \| t 102\.0 s", mon.stdout_text(), re.M),
                           10.0, "a status line with the newest telemetry")
            time.sleep(1.0)  # the batch goes out within 0.5 s
            mon._signal_group(signal.SIGTERM)
            assert wait_exit(mon, 10.0) == 0, mon.stderr_text()
            assert wait_exit(client, 20.0) is not None
    assert mon.returncode == 0, mon.stderr_text()
    assert not listening(web_port)
    pitch = read_back(rrd)[f"/robots/{rid}/estimate/pitch_deg"]
    assert pitch["rows"] == 100 and pitch["timelines"] == {"robot_time", "wall_clock"}
    assert pitch["times"]["robot_time"] == (100_000_000_000, round((100.0 + 0.02 * 99) * 1e9))  # the agent's stamp_s


@pytest.mark.slow
def test_the_demo_serves_the_robot_truth_and_estimate_on_one_robot_time_base(tmp_path):
    """The headless demo with --rerun serve: its URL serves the viewer's page, and the stream its
    simulator and agent send through the demo's server holds both under robots/kenaf/ on the
    documented timelines, truth and estimate on one robot-time base. (The browser's look at a
    served stream is the simulator test's: a headless mission may end on a scheduling hold.)"""
    import urllib.request

    port, grpc_port, web_port = free_port(), free_port(), free_port()
    err_path, out_path = tmp_path / "demo.stderr", tmp_path / "demo.stdout"
    with open(err_path, "w") as err, open(out_path, "w") as out:
        demo = subprocess.Popen(stairpilot_argv("demo", "--headless", "--zenoh-port", str(port),
                                                "--rerun", f"serve={grpc_port}:{web_port}"),
                                stdout=out, stderr=err, cwd=tmp_path)
    rrd = tmp_path / "demo.rrd"
    try:
        deadline = time.monotonic() + 120
        while "→ pitch_up_ascend" not in out_path.read_text():  # sim and agent stream; the climb began
            assert demo.poll() is None and time.monotonic() < deadline, err_path.read_text()
            time.sleep(0.1)
        stderr = err_path.read_text()
        web_url, grpc = WEB_URL.search(stderr)[1], GRPC_URL.search(stderr)[1]
        assert only_on_loopback(grpc_port) and only_on_loopback(web_port)
        with urllib.request.urlopen(web_url, timeout=10) as page:  # the viewer's page, served locally
            assert page.status == 200 and b"Rerun Viewer" in page.read()
        with saver(grpc, rrd, tmp_path) as client:
            time.sleep(6.0)  # a late viewer gets what the server kept, then the live stream
            if demo.poll() is None:
                demo.send_signal(signal.SIGTERM)
            status = demo.wait(60)
            assert wait_exit(client, 20.0) is not None
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
    assert status in (128 + signal.SIGTERM, 1), err_path.read_text()  # stopped, or the mission ended on a hold
    assert not listening(grpc_port) and not listening(web_port)  # the web viewer went with the demo
    pids = [int(p) for p in re.findall(r"started \S+ \(pid (\d+)\)", err_path.read_text())]
    assert pids and all(not Path(f"/proc/{p}").exists() or Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1]
                        .split()[0] in ("Z", "X") for p in pids)
    data = read_back(rrd)
    root = "/robots/kenaf"
    for leaf in ("estimate/pitch_deg", "flippers/front_deg", "estimate/body", "log/phases"):
        assert data[f"{root}/{leaf}"]["timelines"] == {"robot_time", "wall_clock"}, leaf  # the agent
    for leaf in ("truth/pitch_deg", "truth/body"):
        assert data[f"{root}/{leaf}"]["timelines"] == {"robot_time", "sim_time", "wall_clock"}, leaf  # the simulator
    # one robot-time base: the truth and the estimate cover the same stretch of the robot's clock
    est = data[f"{root}/estimate/pitch_deg"]["times"]["robot_time"]
    tru = data[f"{root}/truth/pitch_deg"]["times"]["robot_time"]
    assert abs(est[0] - tru[0]) < 5e9 and abs(est[1] - tru[1]) < 1e9, (est, tru)  # ns
    assert all(e.startswith(root) or e == "/__properties" for e in data), sorted(data)
