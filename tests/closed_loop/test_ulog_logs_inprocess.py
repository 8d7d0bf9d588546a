"""ULog and log download on the in-process vehicle: one real flight writes its .ulg (flightcore.io.ulog) as the core
loop does; pyulog's own command-line tools read it; a pymavlink client lists and downloads it over the LOG_*
protocol (flightcore.io.mavlink.logs, PX4's mavlink_log_handler.cpp), with the bad inputs PX4 meets."""

from __future__ import annotations

import argparse
import io
import os
import sys
from contextlib import redirect_stdout
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M
from pyulog import ULog
from vehicle_harness import InProcessVehicle

from flightcore.io.ulog import FlightULog


class LoggingVehicle(InProcessVehicle):
    """The harness vehicle with the core loop's ULog: a record after every tick, every STATUSTEXT logged."""

    def __init__(self, log_dir: Path):
        super().__init__()
        self.face.logs.log_dir = log_dir
        self.ulog = FlightULog(log_dir, self.commander, self.params, self.sysid, self.home,
                               max_thrust_n=self.core.airframe.max_thrust_n)
        self.face.ulog = self.ulog

    def tick(self) -> None:
        super().tick()
        self.ulog.record(self.record)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """A vehicle that armed, took off, had MPC_XY_CRUISE set in the air, landed and disarmed: one .ulg."""
    log_dir = tmp_path_factory.mktemp("logs")
    outside = log_dir.parent / "secret.ulg"
    outside.write_bytes(b"not yours")
    (log_dir / "2000-01-01").mkdir()
    (log_dir / "2000-01-01" / "link.ulg").symlink_to(outside)  # a crafted entry: never listed, never read
    v = LoggingVehicle(log_dir)
    c = v.client("api")
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 7).result == M.MAV_RESULT_ACCEPTED
    v.run(4)
    c.set_param("MPC_XY_CRUISE", 7.5)
    v.run(1)
    assert c.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    v.run_until(lambda: not v.commander.status.armed, 30, "the disarming after landing")
    v.run(0.1)
    assert len(v.ulog.files) == 1 and v.ulog.file is None
    return v, c, v.ulog.files[0]


def test_a_flight_writes_a_ulog_pyulog_reads(flown, tmp_path, monkeypatch):
    v, _, path = flown
    assert path.parent.parent == v.face.logs.log_dir and path.parent.name.count("-") == 2  # PX4's YYYY-MM-DD/
    from pyulog import info, ulog2csv

    monkeypatch.setattr(sys, "argv", ["ulog_info", str(path)])
    out = io.StringIO()
    with redirect_stdout(out):
        info.main()
    text = out.getvalue()
    for topic in ("vehicle_local_position", "vehicle_attitude", "vehicle_angular_velocity",
                  "vehicle_attitude_setpoint", "actuator_motors", "battery_status", "vehicle_status",
                  "failsafe_flags", "flightstack_controller"):
        assert topic in text
    assert "sys_name: flightstack" in text
    monkeypatch.setattr(sys, "argv", ["ulog2csv", "-o", str(tmp_path), "-m", "vehicle_local_position", str(path)])
    with redirect_stdout(io.StringIO()):
        ulog2csv.main()
    csv = next(tmp_path.glob("*vehicle_local_position_0.csv")).read_text().splitlines()
    assert csv[0].startswith("timestamp,timestamp_sample,xy_valid") and len(csv) > 100

    log = ULog(str(path))
    data = {d.name: d.data for d in log.data_list}
    ctl, pos = data["flightstack_controller"], data["vehicle_local_position"]
    dt = ctl["timestamp"][1:] - ctl["timestamp"][:-1]
    assert (dt == 1000).all()  # every tick, 1 kHz of simulated time
    assert pos["z"].min() < -1.5  # NED: up is negative z, as PX4
    assert abs(float(pos["ref_lat"][0]) - v.home.lat_deg) < 1e-9
    assert set(data["vehicle_status"]["nav_state"]) >= {17, 18}  # PX4's AUTO_TAKEOFF, AUTO_LAND
    assert data["actuator_motors"]["control[0]"].max() > 0.3
    assert len(log.initial_parameters) == len(v.params)  # every parameter in the header
    assert ("MPC_XY_CRUISE" in [name for _, name, _ in log.changed_parameters])  # set in flight: 'P' again
    texts = [m.message for m in log.logged_messages]
    assert "taking off" in texts and "landing" in texts


def test_log_download_lists_and_sends_the_flight_as_px4(flown):
    v, c, path = flown
    c.mav.log_request_list_send(v.sysid, 1, 0, 0xFFFF)
    entry = c.expect("LOG_ENTRY")
    assert (entry.id, entry.num_logs, entry.last_log_num) == (0, 1, 0)  # PX4 counts from 0; the symlink not listed
    assert entry.size == path.stat().st_size and entry.time_utc > 1_600_000_000
    c.mav.log_request_data_send(v.sysid, 1, 0, 0, 0xFFFFFFFF)
    got, ofs = bytearray(), 0
    while True:
        d = c.expect("LOG_DATA")
        assert d.id == 0 and d.ofs == ofs
        got += bytes(d.data[:d.count])
        ofs += d.count
        if d.count < 90:
            break
    assert bytes(got) == path.read_bytes()
    # Bad input, as PX4: past the end → one LOG_DATA of count 0; a log that does not exist → no LOG_DATA (said).
    c.mav.log_request_data_send(v.sysid, 1, 0, entry.size + 1000, 90)
    d = c.expect("LOG_DATA")
    assert (d.count, d.ofs) == (0, entry.size + 1000)
    c.mav.log_request_data_send(v.sysid, 1, 7, 0, 90)
    assert "no log 7" in c.text(lambda t: "log download" in t, timeout_s=1)
    assert c.recv("LOG_DATA", timeout_s=0.5) is None
    c.mav.log_request_end_send(v.sysid, 1)
    c.mav.log_request_data_send(v.sysid, 1, 0, 0, 90)  # after LOG_REQUEST_END: no list, so nothing (PX4)
    assert "LOG_REQUEST_LIST first" in c.text(lambda t: "log download" in t, timeout_s=1)
    assert v.commander.status.landed and not v.commander.status.armed  # the vehicle went on as it was


def test_log_erase_keeps_the_log_being_written_and_nothing_outside(flown):
    v, c, path = flown
    outside = v.face.logs.log_dir.parent / "secret.ulg"
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    v.run(0.2)
    writing = v.ulog.file.path
    c.mav.log_erase_send(v.sysid, 1)
    assert "logs erased: 1 (the log being written kept)" in c.text(lambda t: "erased" in t, timeout_s=1)
    assert not path.exists() and writing.exists() and outside.read_bytes() == b"not yours"
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
    v.run(0.1)
    c.mav.log_request_list_send(v.sysid, 1, 0, 0xFFFF)
    entry = c.expect("LOG_ENTRY")
    assert entry.num_logs == 1 and entry.size == os.path.getsize(writing)


def test_flightstack_log_summarises_a_ulog(flown, capsys, tmp_path):
    from flightstack import logview

    v, _, _ = flown
    path = v.ulog.files[-1]
    assert logview.run(argparse.Namespace(file=path, plot=None, json=False)) == 0
    out = capsys.readouterr().out
    assert "ULog: flightstack" in out and "flightstack_controller" in out and "1000.0 Hz" in out
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(path.read_bytes()[:12])  # cut inside its header: one line and exit code 2
    assert logview.run(argparse.Namespace(file=cut, plot=None, json=False)) == 2
    assert "not a readable ULog" in capsys.readouterr().err
