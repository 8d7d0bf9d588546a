"""MAVLink FTP with the real MAVProxy, then MAVSDK-Python's ftp plugin, against one real vehicle (`flightstack up`,
tests/compat/compat_vehicle.py): MAVProxy's param module fetches `@PARAM/param.pck?withdefaults=1` by FTP when the
vehicle offers it (as it does from PX4, which serves the file: src/modules/mavlink/mavlink_ftp_param.cpp), and its
ftp module lists, gets and checks the CRC of the served files; MAVSDK lists, downloads (plain and burst) and
compares CRCs; a path out of the served tree is refused to both. MAVProxy's nsh module runs a line in the
vehicle's MAVLink shell. How MAVProxy is run:
tests/compat/test_compat_mavproxy.py; MAVSDK: tests/compat/test_compat_mavsdk.py."""

import json
import lzma
import re
import time
import zlib

from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle
from test_compat_mavproxy import MavProxy
from test_compat_mavsdk import run_scenario

from flightcore.params.store import BY_NAME, PARAMS

SCENARIO = r'''
async def ftp(drone, instance):
    d = os.environ["DOWNLOAD_DIR"]
    listed = await drone.ftp.list_directory("/etc/extras")
    out("listed", entries=[(e.name, str(e.entry_type), e.size_bytes) for e in listed.entries])
    async for _ in drone.ftp.download("etc/extras/parameters.json.xz", d, False):
        pass
    out("identical", same=await drone.ftp.are_files_identical(os.path.join(d, "parameters.json.xz"),
                                                              "etc/extras/parameters.json.xz"))
    async for _ in drone.ftp.download("@PARAM/param.pck", d, True):  # a burst
        pass
    out("burst", size=os.path.getsize(os.path.join(d, "param.pck")))
    try:
        async for _ in drone.ftp.download("../../etc/passwd", d, False):
            pass
        out("escaped")
    except Exception as e:
        out("refused", error=str(e))


'''


def mavsdk_ftp(tmp_path, instance: int, vehicle, timeout: float = 30) -> dict:
    """The scenario in a subprocess of its own session (mavsdk-grpc can hang at exit): each step it reached."""
    (tmp_path / "dl").mkdir()
    return run_scenario(tmp_path, "ftp", instance, vehicle, timeout, SCENARIO,
                        env={"DOWNLOAD_DIR": str(tmp_path / "dl")})


def test_mavproxy_and_mavsdk_fetch_parameters_list_and_get_files_by_ftp(spawn, tmp_path):
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    proxy = MavProxy(inst, tmp_path)
    try:
        _, detected_at, _ = proxy.expect(r"Detected vehicle (\d+):(\d+)")
        m, got_at, _ = proxy.expect(r"Received (\d+) parameters \(ftp\)")  # the file, not the PARAM_VALUE list
        assert int(m[1]) == len(PARAMS)
        assert got_at - detected_at < 5.0, f"parameters {got_at - detected_at:.1f} s after detection"
        m, _, _ = proxy.expect(r"MIS_TAKEOFF_ALT\s+(\S+)", proxy.send("param show MIS_TAKEOFF_ALT"))
        assert float(m[1]) == BY_NAME["MIS_TAKEOFF_ALT"].default

        # The vehicle's shell from MAVProxy's nsh module (SERIAL_CONTROL, device SHELL, RESPOND | MULTI | EXCLUSIVE,
        # lines ending in \r\n, empty polls): its answer is printed as it comes; "." leaves it (MAVProxy's
        # `nsh stop` would go to the shell as a line once it has started)
        proxy.send("module load nsh")
        proxy.send("nsh start")
        mark = proxy.send("param show SYS_HITL")
        proxy.expect(rf"^x   SYS_HITL \[\d+,{len(PARAMS)}\] : {int(BY_NAME['SYS_HITL'].default)}$", mark)
        proxy.expect(rf"1/{len(PARAMS)} parameters shown\.", mark)
        proxy.send(".")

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
        proxy.close()  # the API port is MAVSDK's now

    s = mavsdk_ftp(tmp_path, inst, vehicle)
    report = s["_report"]
    assert s["identical"]["same"] is True, report  # MAVSDK's CRC-32 of its copy = the vehicle's CalcFileCRC32
    got = (tmp_path / "dl" / "parameters.json.xz").read_bytes()
    assert got == data and s["burst"]["size"] > 1000, report
    assert "FILE_PROTECTED" in s["refused"]["error"] and "escaped" not in s, report
    listed = {name: size for name, _, size in s["listed"]["entries"]}
    assert listed.get("parameters.json.xz") == len(data) and "component_general.json.xz" in listed, report
