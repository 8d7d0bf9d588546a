"""MAVLink FTP with the real MAVProxy against a real vehicle (`flightstack up`, tests/compat/compat_vehicle.py):
MAVProxy's param module fetches `@PARAM/param.pck?withdefaults=1` by FTP when the vehicle offers it (as it does
from PX4, which serves the file: src/modules/mavlink/mavlink_ftp_param.cpp), and its ftp module lists, gets and
checks the CRC of the served files; a path out of the served tree is refused. How MAVProxy is run:
tests/compat/test_compat_mavproxy.py."""

import json
import lzma
import re
import time
import zlib

from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle
from test_compat_mavproxy import MavProxy

from flightcore.params.store import BY_NAME, PARAMS


def test_mavproxy_fetches_parameters_by_ftp_and_lists_and_gets_files(spawn, tmp_path):
    inst, _ = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    proxy = MavProxy(inst, tmp_path)
    try:
        _, detected_at, _ = proxy.expect(r"Detected vehicle (\d+):(\d+)")
        m, got_at, _ = proxy.expect(r"Received (\d+) parameters \(ftp\)")  # the file, not the PARAM_VALUE list
        assert int(m[1]) == len(PARAMS)
        assert got_at - detected_at < 5.0, f"parameters {got_at - detected_at:.1f} s after detection"
        m, _, _ = proxy.expect(r"MIS_TAKEOFF_ALT\s+(\S+)", proxy.send("param show MIS_TAKEOFF_ALT"))
        assert float(m[1]) == BY_NAME["MIS_TAKEOFF_ALT"].default

        mark = proxy.send("ftp list @MAV_LOG")  # PX4's virtual directory of the logs: this run's .tlog is there
        proxy.expect(r"^\s+\S+\.tlog\t\d+", mark)
        proxy.expect(r"Total size", mark)
        local = tmp_path / "parameters.json.xz"
        mark = proxy.send(f"ftp get etc/extras/parameters.json.xz {local}")
        m, _, _ = proxy.expect(r"Wrote (\d+) bytes to", mark)
        deadline = time.monotonic() + 5  # MAVProxy says so before its file is closed (it drops it unclosed)
        while not (local.exists() and local.stat().st_size == int(m[1])):
            assert time.monotonic() < deadline, "MAVProxy's file is not whole"
            time.sleep(0.05)
        data = local.read_bytes()
        names = {p["name"] for p in json.loads(lzma.decompress(data))["parameters"]}
        assert names == {p.name for p in PARAMS}
        m, _, _ = proxy.expect(r"crc: \S+ 0x([0-9a-f]{8})", proxy.send("ftp crc etc/extras/parameters.json.xz"))
        assert int(m[1], 16) == zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF  # MAVLink's CRC-32, as PX4's crc32part

        mark = proxy.send(f"ftp get ../../../etc/passwd {tmp_path / 'passwd'}")
        proxy.expect(r"ftp open failed", mark)
        proxy.expect(re.escape("FTP: '../../../etc/passwd' refused"), mark)  # the vehicle's STATUSTEXT
        assert not (tmp_path / "passwd").exists()
    finally:
        proxy.close()
