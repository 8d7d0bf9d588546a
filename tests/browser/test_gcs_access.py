"""Who may command the vehicle through the ground station's page, and what the page shows of text from outside
(docs/security.md, "The page"), against one real vehicle (`flightstack up`, made once for the module) that has a
MAVLink signing key, so that it takes only signed commands: the ground station's own link signs.

- A raw websocket client (python `websockets`) is refused — HTTP 403 — with a foreign Origin, another name for
  this machine in Host (DNS rebinding), no Origin, no token or a wrong one; with the page's own origin and the
  token, the same forged Arm message arms the vehicle (so the refusals are what stops it), through the ground
  station's signed link, while an unsigned client's Arm is dropped.
- In the real browser, a page served from another port opens websockets to the ground station — the token in
  its URL, and the ground station's cookie in the browser — and sends that Arm message: refused, and the vehicle
  stays disarmed. The page's own URL without its token, with a stale one, or under another name shows why.
- A status text `<img src=x onerror=…>` published on zenoh, a parameter name with markup sent back by the vehicle
  in a MAVLink STATUSTEXT, and a vehicle heard on zenoh only whose mode and controller are markup: all shown as
  literal text, nothing of them runs, and that vehicle is marked unverified.
"""

import http.server
import json
import secrets
import socket
import threading
import time
from functools import partial
from pathlib import Path

import msgspec
import pytest
import zstandard
from cli_process import Proc
from pymavlink.dialects.v20 import common as M
from sim_instances import free_instance
from test_gcs_browser import (  # noqa: F401 (browser: the fixture)
    ARTIFACTS,
    REBIND_NAME,
    VIEWPORT,
    browser,
    free_tcp_port,
    link_in,
    open_page,
    shrink_scene,
    wait_text,
    zenoh_client,
)
from test_gcs_controls import Watch, choose, open_folder
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from flightproto import signing
from flightproto import telemetry as schema
from flightproto.ports import api_port, onboard_port
from gcs.access import TOKEN_ENV
from groundtools.missionclient import connect as connect_mavlink

TIMEOUT_S = 30.0
VISER_PROTOCOL = "viser-v1.1.1"  # the subprotocol viser's own client asks for (its version)
FAKE_SYSID = 101  # a vehicle nobody runs (instance 100 is no test's): heard on zenoh only


class Station:
    def __init__(self, up: Proc, instance: int, port: int, url: str, key: bytes):
        self.up, self.instance, self.port, self.url = up, instance, port, url
        self.sysid = 1 + instance
        self.token = url.rpartition("token=")[2]
        self.origin = f"http://127.0.0.1:{port}"
        self.watch = Watch(instance, up)
        with self.watch.io:  # the test's own client holds the key too: the vehicle drops what is not signed
            self.watch.mav.setup_signing(key, sign_outgoing=True)

    def disarmed_throughout(self, seconds: float) -> None:
        """The vehicle's own heartbeats, on its API link, say disarmed for `seconds` on end and at least once
        after that (they come at 1 Hz)."""
        end = time.monotonic() + seconds
        beat = self.watch.heartbeat
        while time.monotonic() < end or self.watch.heartbeat is beat:
            assert not self.watch.armed(), f"the vehicle armed\n{self.up.text()}"
            assert time.monotonic() < end + 5.0, "no heartbeat came while watching"
            time.sleep(0.05)
        if self.watch.heartbeat is not beat:
            assert not self.watch.armed(), f"the vehicle armed\n{self.up.text()}"


@pytest.fixture(scope="module")
def station(tmp_path_factory):
    d = tmp_path_factory.mktemp("gcs-access")
    instance, port = free_instance(), free_tcp_port()
    key, key_file = secrets.token_bytes(32), signing.key_path(instance)  # under this run's XDG_DATA_HOME
    signing.save_key(key_file, key)
    up = Proc(["up", "--speed", "1", "--instance", str(instance), "--gcs-port", str(port), "--params",
               str(d / "p.json"), "--log-dir", str(d / "logs")], d)
    s = None
    try:
        url = link_in(up.wait_line(f"ground station on http://127.0.0.1:{port}/", stream="out"))
        up.wait_line("telemetry on zenoh")
        s = Station(up, instance, port, url, key)
        s.watch.until(lambda: s.watch.heartbeat and s.watch.status, "a heartbeat and a zenoh status record")
        yield s
    finally:
        if s is not None:
            s.watch.close()
        up.kill()
        key_file.unlink()  # the instance's next vehicle (another test's) flies unsigned


@pytest.fixture(scope="module")
def own_page(station, browser):  # noqa: F811
    """The page as its user opens it, on the printed link: its context holds the ground station's cookie."""
    context = browser.new_context(viewport=VIEWPORT)
    page = open_page(browser, station.url, context)
    wait_text(page, f"vehicle {station.sysid} · AUTO.LOITER · disarmed")
    shrink_scene(page)  # nothing here looks at the 3D scene: drawn small, it leaves the page's thread to the tests
    open_folder(page, "Plots")  # folded away: redrawing 1 kHz plots slows the browser down most
    yield page
    context.close()


def ws_open(station: Station, path: str = "/", origin: str | None = None, host: str | None = None,
            cookie: str | None = None):
    """A raw websocket to the ground station, as a script (or a forged page) would open it."""
    host = host or f"127.0.0.1:{station.port}"
    sock = socket.create_connection(("127.0.0.1", station.port), timeout=5)
    # close_timeout: a client that reads nothing has a full queue, and would wait for the server's close frame
    return connect(f"ws://{host}{path}", sock=sock, origin=origin, subprotocols=[VISER_PROTOCOL], open_timeout=5,
                   close_timeout=0.5, additional_headers={"Cookie": cookie} if cookie else None)


def button_ids(conn, labels, timeout_s: float = 10.0) -> dict:
    """The uuids of the page's buttons, from the messages the ground station sends a connected client (viser's
    wire format: two little-endian u64 sizes, zstd-compressed msgpack, binary buffers)."""
    found: dict = {}
    deadline = time.monotonic() + timeout_s
    while set(labels) - set(found):
        assert time.monotonic() < deadline, f"buttons {set(labels) - set(found)} never sent"
        raw = conn.recv(timeout=timeout_s)
        size, packed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
        inner = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(raw[16:16 + packed], size))
        for m in inner["messages"]:
            if m.get("type") == "GuiButtonMessage" and m["props"].get("label") in labels:
                found[m["props"]["label"]] = m["uuid"]
    return found


def click_messages(uuid: str) -> list[bytes]:
    """What viser's client sends to click a button: its camera first (viser takes a client's clicks only once it
    has its camera), then the click (client/src/components/Button.tsx)."""
    camera = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 5.0], "fov": 1.0,
              "near": 0.01, "far": 100.0, "image_height": 700, "image_width": 1100, "look_at": [0.0, 0.0, 0.0],
              "up_direction": [0.0, 0.0, 1.0]}
    click = {"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": True}}
    return [msgspec.msgpack.encode(camera), msgspec.msgpack.encode(click)]


@pytest.fixture(scope="module")
def forged(station):
    """The Arm and Disarm clicks, forged from the uuids an accepted client learns: the attacker's best case."""
    with ws_open(station, f"/?token={station.token}", origin=station.origin) as conn:
        ids = button_ids(conn, ("Arm", "Disarm"))
    return {label: click_messages(uuid) for label, uuid in ids.items()}


def test_only_the_ground_station_holds_the_token(station):
    """`up` hands the page's token to the gcs alone, in its environment: not on a command line (ps), and not to the
    simulator or the core."""
    def environ(pid: int) -> dict:
        raw = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        return dict(item.decode(errors="replace").split("=", 1) for item in raw if b"=" in item)

    pids = {name: int(station.up.wait_line(rf"^up: {name}\s+pid \d+", stream="out").split("pid ")[1].split(":")[0])
            for name in ("sitl", "core", "gcs")}
    assert environ(pids["gcs"]).get(TOKEN_ENV) == station.token
    for name in ("sitl", "core"):
        assert TOKEN_ENV not in environ(pids[name]), name
    for pid in pids.values():
        assert station.token not in Path(f"/proc/{pid}/cmdline").read_text()


def test_a_raw_websocket_needs_the_pages_origin_and_host_and_the_token(station, forged):
    t, port = station.token, station.port
    refused = {
        "foreign origin": dict(path=f"/?token={t}", origin="http://evil.example"),
        "another port's origin": dict(path=f"/?token={t}", origin=f"http://127.0.0.1:{port + 1}"),
        "no origin": dict(path=f"/?token={t}"),
        "DNS rebinding": dict(path=f"/?token={t}", origin=f"http://evil.example:{port}", host=f"evil.example:{port}"),
        "no token": dict(origin=station.origin),
        "wrong token": dict(path="/?token=" + "x" * len(t), origin=station.origin),
        "wrong cookie": dict(origin=station.origin, cookie=f"flightstack-gcs-{port}={'y' * len(t)}"),
    }
    for what, how in refused.items():
        with pytest.raises(InvalidStatus) as e:
            ws_open(station, **how)
        assert e.value.response.status_code == 403, what
        assert b"refused: " in e.value.response.body, (what, e.value.response.body)
    station.disarmed_throughout(0.3)
    station.up.wait_line(r"gcs: refused a websocket \(a websocket from 'http://evil.example' is refused")
    # An Arm without the signing key: dropped by the vehicle (so the arming below is the ground station's signed
    # link at work).
    rejected = station.watch.status["links"]["api"]["signing_rejected"]
    rogue = connect_mavlink(f"udpout:127.0.0.1:{api_port(station.instance)}", source_system=250)
    rogue.mav.command_long_send(station.sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    station.watch.until(lambda: station.watch.status["links"]["api"]["signing_rejected"] > rejected,
                        "the unsigned Arm counted as rejected")
    rogue.close()
    station.disarmed_throughout(0.3)
    # The page's own origin with the cookie (as the browser sends it) or the token: in, and the forged click
    # that the refused ones could not send arms the vehicle.
    ws_open(station, origin=station.origin, cookie=f"flightstack-gcs-{port}={t}").close()
    with ws_open(station, f"/?token={t}", origin=station.origin) as conn:
        for m in forged["Arm"]:
            conn.send(m)
        station.watch.until(station.watch.armed, "the forged Arm, sent on an accepted websocket, to arm")
        for m in forged["Disarm"]:
            conn.send(m)
        station.watch.until(lambda: not station.watch.armed(), "the vehicle disarmed again")


FOREIGN_PAGE = """<!doctype html><title>not the ground station</title><script>
window.__attempts = [];
const forged = %(messages)s.map(m => new Uint8Array(m));
function attempt(url) {
  return new Promise(done => {
    const ws = new WebSocket(url, ["%(protocol)s"]);
    ws.binaryType = "arraybuffer";
    ws.onopen = () => {
      forged.forEach(m => ws.send(m));
      window.__attempts.push({url, opened: true});
      setTimeout(() => ws.close(), 500);
    };
    ws.onclose = ev => { window.__attempts.push({url, closed: ev.code}); done(); };
  });
}
(async () => { for (const url of %(urls)s) await attempt(url); window.__done = true; })();
</script>"""


@pytest.fixture
def foreign_site(tmp_path):
    """A tiny web server on another port of this machine, serving tmp_path."""
    port = free_tcp_port()
    server = http.server.ThreadingHTTPServer(("127.0.0.1", port),
                                             partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield port
    server.shutdown()
    server.server_close()


def test_a_page_from_another_port_cannot_command_the_vehicle(station, forged, own_page, foreign_site, tmp_path):
    p = station.port
    urls = [f"ws://127.0.0.1:{p}/?token={station.token}", f"ws://127.0.0.1:{p}/", f"ws://localhost:{p}/"]
    (tmp_path / "index.html").write_text(FOREIGN_PAGE % {"messages": json.dumps([list(m) for m in forged["Arm"]]),
                                                         "protocol": VISER_PROTOCOL, "urls": json.dumps(urls)})
    # In the browser that holds the ground station's page (and its cookie), as a user's other tab would be.
    page = own_page.context.new_page()
    try:
        page.goto(f"http://127.0.0.1:{foreign_site}/")
        page.wait_for_function("window.__done === true", timeout=TIMEOUT_S * 1000)
        attempts = page.evaluate("window.__attempts")
        assert attempts and not any(a.get("opened") for a in attempts), attempts
        assert len(attempts) == len(urls), attempts
    finally:
        page.close()
    station.disarmed_throughout(1.0)
    station.up.wait_line(rf"a websocket from 'http://127.0.0.1:{foreign_site}' is refused")
    wait_text(own_page, f"vehicle {station.sysid} · AUTO.LOITER · disarmed")  # the page itself still works


def test_the_page_without_its_token_or_under_another_name_shows_why(station, browser):  # noqa: F811
    context = browser.new_context(viewport=VIEWPORT)
    try:
        page = context.new_page()
        sockets = []
        page.on("websocket", sockets.append)
        for url, why in ((f"http://127.0.0.1:{station.port}/", "no token: open the link the ground station printed"),
                         (f"http://127.0.0.1:{station.port}/?token=stale{station.token[5:]}",
                          "this link's token is not this run's"),
                         (f"http://{REBIND_NAME}:{station.port}/?token={station.token}",
                          f"a request for '{REBIND_NAME}:{station.port}' is refused")):
            response = page.goto(url)
            assert response.status == 403, url
            wait_text(page, why, 10.0)
            assert page.get_by_role("button", name="Arm").count() == 0
        assert not sockets, "a refused page opened a websocket"
        assert not context.cookies(), context.cookies()  # and was given no cookie
    finally:
        context.close()
    station.disarmed_throughout(0.3)


def publish_fake_vehicle(session, stop: threading.Event) -> None:
    """A vehicle on zenoh only, as anyone on the machine can publish one, its mode and controller markup."""
    t = 0.0
    while not stop.is_set():
        t += 0.2
        base = {"v": schema.VERSION, "sysid": FAKE_SYSID, "t": t, "wall": time.time()}
        session.put(schema.key(FAKE_SYSID, "state"), schema.encode_json(
            {**base, "pos": [1.0, 1.0, 0.0], "quat": [1.0, 0.0, 0.0, 0.0], "speed": 0.0}))
        session.put(schema.key(FAKE_SYSID, "status"), schema.encode_json(
            {**base, "mode": '<img src=x onerror="window.__pwned=2">', "armed": False, "landed": True,
             "controller": "<script>window.__pwned=3</script>", "battery": {"percent": "<b id=pwn2>9</b>"}}))
        stop.wait(0.2)


def test_text_from_zenoh_and_mavlink_shows_as_text_and_a_zenoh_only_vehicle_is_unverified(station, own_page):
    page, watch = own_page, station.watch
    # the real vehicle answers on its onboard link, and the ground station's link signs
    wait_text(page, f"MAVLink: heartbeat heard on 127.0.0.1:{onboard_port(station.instance)} (signed)")
    session = zenoh_client()
    stop = threading.Event()
    fake = threading.Thread(target=publish_fake_vehicle, args=(session, stop), daemon=True)
    try:
        # Status texts on the vehicle's zenoh events, where the page reads what the vehicle said. Unescaped, viser's
        # markdown makes both elements, and the iframe's script runs in the page's origin (it could click Arm).
        img = '<img src=x onerror="window.__pwned=1">'
        frame = '<iframe srcdoc="<script>parent.__pwned=4</script>"></iframe>'
        for text in (frame, img):
            session.put(schema.key(station.sysid, "events"), schema.encode_json(
                {"v": schema.VERSION, "sysid": station.sysid, "t": 1.0, "wall": time.time(), "text": text,
                 "severity": 4}))
            wait_text(page, f"› {text}")
        # A parameter name with markup: the vehicle refuses it in a STATUSTEXT, which reaches the page over
        # MAVLink (its onboard link) and over zenoh.
        with watch.io:
            watch.mav.mav.param_set_send(station.sysid, 1, b"<i id=pwn>x</i>", 1.0, 9)
        wait_text(page, "vehicle: unknown parameter <i id=pwn>x</i>")  # the MAVLink log
        wait_text(page, "› unknown parameter <i id=pwn>x</i>")  # the HUD's events, from zenoh
        fake.start()
        station.up.wait_line(f"gcs: vehicle {FAKE_SYSID} seen")
        try:
            choose(page, "Vehicle", f"vehicle {FAKE_SYSID}")
        except Exception:
            page.screenshot(path=str(ARTIFACTS / "gcs-choose-failed.png"))
            raise
        wait_text(page, f"vehicle {FAKE_SYSID} · <img src=x onerror=" + '"window.__pwned=2"> · disarmed')
        wait_text(page, "controller <script>window.__pwned=3</script>")
        wait_text(page, f"unverified: heard on zenoh only — no MAVLink heartbeat from sysid {FAKE_SYSID}")
        wait_text(page, "battery <b id=pwn2>9</b> %")
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "gcs-escaped-text.png"))
        assert page.evaluate("window.__pwned") is None
        assert page.locator("#pwn, #pwn2, img[src='x'], iframe").count() == 0
    finally:
        stop.set()
        if fake.is_alive():
            fake.join(2.0)
        session.close()
