"""MAVSDK-Python's own log_files plugin against a real vehicle (`flightstack up`, started as
tests/compat/test_compat_mavsdk.py starts it), in one flight: arm and disarm make the core write one .ulg
(PX4's logger, SDLOG_MODE 0); `log_files.get_entries` lists it over LOG_REQUEST_LIST / LOG_ENTRY and
`log_files.download_log_file` fetches it over LOG_REQUEST_DATA / LOG_DATA (MAVSDK asks chunk by chunk and fills
gaps), byte for byte the file the core wrote; `log_files.erase_all_log_files` (LOG_ERASE) then removes it. Then
MAVSDK's shell plugin (SERIAL_CONTROL, device SHELL): `shell.receive()` subscribed, `shell.send` of
`commander status`, a line longer than one SERIAL_CONTROL (MAVSDK sends its pieces without RESPOND) right after it,
and `param show SYS_HITL`: each answered whole, ending in pxh's prompt."""

import re
import time

from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle
from test_compat_mavsdk import run_scenario

from flightcore.params.store import BY_NAME

LONG_LINE = "# a comment of 92 characters, more than the 70 of one SERIAL_CONTROL: MAVSDK sends it in two"
SCENARIO = f"LONG_LINE = {LONG_LINE!r}\n" + r'''
async def log_files(drone, instance):
    await drone.action.arm()
    await first(drone.telemetry.armed(), bool, 5, "armed")
    await asyncio.sleep(0.5)  # 2.5 s of simulated time armed on the ground
    await drone.action.disarm()
    await first(drone.telemetry.armed(), lambda a: not a, 5, "disarmed")
    entries = await drone.log_files.get_entries()
    out("entries", entries=[{"id": e.id, "date": e.date, "size": e.size_bytes} for e in entries])
    path = os.path.join(os.environ["LOG_DOWNLOAD_DIR"], "downloaded.ulg")
    last = None
    async for progress in drone.log_files.download_log_file(entries[-1], path):
        last = progress.progress
    import glob
    written = sorted(glob.glob(os.path.join(os.environ["VEHICLE_LOG_DIR"], "**", "*.ulg"), recursive=True))
    same = [open(w, "rb").read() == open(path, "rb").read() for w in written]
    out("downloaded", path=path, progress=last, written=len(written), same=same)
    await drone.log_files.erase_all_log_files()
    out("erased")

    from mavsdk_grpc.shell import Device
    said = []  # the shell's answer as MAVSDK hands it over, piece by piece

    async def listen():
        async for r in drone.shell.receive():
            said.append(r.data)

    async def until(done, timeout):
        deadline = time.monotonic() + timeout
        while not done("".join(said)):
            if time.monotonic() > deadline:
                return False
            await asyncio.sleep(0.01)
        return True

    listener = asyncio.ensure_future(listen())
    # MAVSDK asks for an answer (RESPOND) only once its receiver is subscribed inside mavsdk_server, and the gRPC
    # stream may get there after a send: without it the vehicle, as PX4, runs the line and ends the session
    # unanswered. So a line that runs nothing (a comment) until its echo comes back.
    for tries in range(1, 21):
        await drone.shell.send("# ready", Device.SHELL)
        if await until(lambda t: "# ready\n" in t, 0.25):
            break
    await drone.shell.send("commander status", Device.SHELL)  # back to back: not yet answered when the next comes
    await drone.shell.send(LONG_LINE, Device.SHELL)
    await drone.shell.send("param show SYS_HITL", Device.SHELL)
    await until(lambda t: "parameters shown.\npxh> " in t, 5)
    listener.cancel()
    out("shell", tries=tries, text="".join(said))


'''


def run(tmp_path, instance: int, vehicle, timeout: float) -> dict:
    """The scenario in a subprocess of its own session (mavsdk-grpc can hang at exit): each step it reached."""
    return run_scenario(tmp_path, "log_files", instance, vehicle, timeout, SCENARIO,
                        env={"LOG_DOWNLOAD_DIR": str(tmp_path), "VEHICLE_LOG_DIR": str(tmp_path / "logs")})


def test_mavsdk_log_files_lists_downloads_and_erases_the_flights_ulog(spawn, tmp_path):
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    s = run(tmp_path, inst, vehicle, timeout=40)
    report = s["_report"]
    entries = s["entries"]["entries"]
    assert len(entries) == 1 and entries[0]["id"] == 0, report  # PX4 numbers its logs from 0
    # LOG_ERASE has no answer (MAVSDK returns once it is sent): the file goes from disk when the vehicle has read it.
    deadline = time.monotonic() + 5.0
    while list((tmp_path / "logs").rglob("*.ulg")) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert s["erased"] and not list((tmp_path / "logs").rglob("*.ulg")), report  # LOG_ERASE: gone from disk
    got = open(s["downloaded"]["path"], "rb").read()
    assert len(got) == entries[0]["size"] > 1000 and got[:7] == b"ULog\x01\x12\x35", report
    d = s["downloaded"]
    assert d["progress"] > 0.9 and d["written"] == 1 and d["same"] == [True], report  # byte for byte the .ulg

    text = s["shell"]["text"]
    status = answer(text, "commander status")  # said whole though the long line came before it was sent
    assert re.match(r"armed: no\nmode: \S+\nlanded: yes\nt: [\d.]+ s\n", status), report
    assert "failsafes: none\nfailures injected: none\n" in status, report
    assert answer(text, LONG_LINE) == "", report  # both pieces echoed, the line run (a comment: nothing said)
    hitl = BY_NAME["SYS_HITL"]
    assert re.search(rf"^x   SYS_HITL \[\d+,\d+\] : {int(hitl.default)}\n", answer(text, "param show SYS_HITL"),
                     re.M), report
    assert text.endswith(f"1/{len(BY_NAME)} parameters shown.\npxh> "), report


def answer(text: str, line: str) -> str:
    """What the shell said to `line`: from its echo to the next prompt."""
    start = text.find(line + "\n")
    assert start >= 0, f"no echo of {line!r} in:\n{text}"
    end = text.find("pxh> ", start)
    assert end >= 0, f"no prompt after {line!r} in:\n{text}"
    return text[start + len(line) + 1:end]
