"""The ground station in a real browser: Debian's chromium driven by Playwright (never a downloaded browser).

The page, opened on the link with its token that `up`/`gcs` print, loads and shows the vehicle; clicking Arm
arms it (checked over MAVLink by an independent pymavlink client); Take off raises it (checked over zenoh by an
independent client); the page survives a vehicle restart and shows bad telemetry as a warning. Screenshots are
kept in test-artifacts/.

The vehicle flies in real time: what is checked is the page as its user sees it, updated on the wall clock.
"""

import json
import re
import time
from contextlib import contextmanager
from pathlib import Path

import msgspec
import pytest
from netutil import free_tcp_port, zenoh_client  # noqa: F401 (used by test_gcs_controls too)
from playwright.sync_api import sync_playwright
from pymavlink import mavutil
from sim_instances import free_instance

from flightproto import telemetry as schema
from flightproto.ports import api_client_port

CHROMIUM = "/usr/bin/chromium"
REBIND_NAME = "rebind.flightstack.test"  # a name that resolves to this machine, as after DNS rebinding
ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run",
        f"--host-resolver-rules=MAP {REBIND_NAME} 127.0.0.1"]
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"
TIMEOUT_S = 40.0


@pytest.fixture(scope="module")
def browser(every_cpu):
    assert Path(CHROMIUM).exists(), f"{CHROMIUM} is missing: install Debian's chromium (the README's test command does)"
    with every_cpu():  # Playwright's driver and the browser it starts: not on the CPU this test's vehicle flies on
        p = sync_playwright().start()
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
    yield b
    b.close()
    p.stop()


_SOCKETS = {}  # page → the websocket it talks to the ground station on
VIEWPORT = {"width": 1100, "height": 700}  # small: chromium draws WebGL in software here, and every pixel costs CPU


def link_in(line: str) -> str:
    """The page's link, token included, from a `ground station on http://…/?token=…` line."""
    m = re.search(r"http://\S+/\?token=[\w-]+", line)
    assert m, f"no link with a token in {line!r}"
    return m.group(0)


def open_page(browser, url: str, context=None):
    """A new page (in a new browser context, so without the cookies of any other, unless `context` is given)."""
    page = (context or browser).new_page(**({} if context else {"viewport": VIEWPORT}))
    page.on("websocket", lambda ws: _SOCKETS.__setitem__(page, ws))
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        try:
            page.goto(url, timeout=5000)
            return page
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


@contextmanager
def sent(page, value, timeout_s: float = 10.0):
    """Returns once the page has sent the ground station an input's new `value` (viser's GuiUpdateMessage,
    msgpack on its websocket; the page sends one only for what the test changes): the page throttles an
    input's changes to one per 50 ms while a click goes at once, so a button that reads an input is clicked
    only after the input's change has left."""
    def carries(payload) -> bool:
        if not isinstance(payload, bytes):
            return False
        m = msgspec.msgpack.decode(payload)
        return m.get("type") == "GuiUpdateMessage" and m["updates"].get("value") == value

    with _SOCKETS[page].expect_event("framesent", carries, timeout=timeout_s * 1000):
        yield


def click(page, name: str) -> None:
    """A button, clicked as soon as it is there: its click event dispatched to the button itself. Not a forced
    click at its place: a folder opening just before still moves the buttons, and a forced click landed on the
    one above ("Set parameter" for "Fetch parameters"); nor Playwright's own click, which waits for the button to
    hold still for two frames in a row — seconds a click on a busy machine, the page drawing its scene in
    software. What a click did is checked on the vehicle anyway."""
    page.get_by_role("button", name=name, exact=True).dispatch_event("click")


def wait_text(page, text: str, timeout_s: float = TIMEOUT_S) -> None:
    page.get_by_text(text).first.wait_for(timeout=timeout_s * 1000)


POSITION = re.compile(r"position N (-?\d+\.\d\d) E (-?\d+\.\d\d) U (-?\d+\.\d\d) m")


def hud_position(page, near, tol_m: float, timeout_s: float = TIMEOUT_S) -> tuple[float, float, float]:
    """North, east, up as the HUD shows them, once within `tol_m` of `near` on every axis."""
    deadline = time.monotonic() + timeout_s
    while True:
        m = POSITION.search(page.locator("body").inner_text())
        got = tuple(float(c) for c in m.groups()) if m else None
        if got and all(abs(g - w) <= tol_m for g, w in zip(got, near, strict=True)):
            return got
        assert time.monotonic() < deadline, f"the HUD shows {got}, not within {tol_m} m of {near}"
        time.sleep(0.2)


def check_follow(page, target, tol_m: float = 0.3) -> None:
    """Ticking "Follow" turns the page's camera to the vehicle at `target`: seen in the camera the page reports
    back to the ground station (viser's ViewerCameraMessage, msgpack on its websocket)."""
    def looks_at_target(payload) -> bool:
        if not isinstance(payload, bytes):
            return False
        m = msgspec.msgpack.decode(payload)
        return m.get("type") == "ViewerCameraMessage" and all(
            abs(a - b) <= tol_m for a, b in zip(m["look_at"], target, strict=True))

    with _SOCKETS[page].expect_event("framesent", looks_at_target, timeout=10_000):
        page.get_by_role("checkbox", name="Follow", exact=True).dispatch_event("click")


SCENE_SIZE_JS = """px => {
    const scene = document.querySelector("canvas[data-test-scene]")  // the one shrunk before, or the largest
        || [...document.querySelectorAll("canvas")].sort((a, b) => b.width * b.height - a.width * a.height)[0];
    scene.dataset.testScene = "1";
    for (const box of [scene.parentElement, scene.parentElement.parentElement]) {  // what three.js sizes it by
        for (const [k, v] of [["width", px[0]], ["height", px[1]], ["flex", "none"]]) {
            if (px.length) box.style.setProperty(k, v, "important"); else box.style.removeProperty(k);
        }
    }
}"""


def shrink_scene(page):
    """Draws the page's 3D scene (viser's canvas) at 48 × 32 px until restore_scene: drawn by chromium in software
    WebGL here, at full size it holds the page's main thread, and every Playwright action waits on that thread (a
    bare evaluate: 0.1-0.7 s at 825 × 525 px, 0.02 s at 48 × 32). The scene still runs (hidden, viser's client
    would stop taking its messages); only the Follow check looks at it, and it is restored for that."""
    page.evaluate(SCENE_SIZE_JS, ["48px", "32px"])


def restore_scene(page):
    page.evaluate(SCENE_SIZE_JS, [])


def test_the_page_shows_the_vehicle_arms_it_and_takes_it_off(spawn, tmp_path, browser):
    instance, port = free_instance(), free_tcp_port()
    sysid = 1 + instance
    up = spawn(["up", "--speed", "1", "--instance", instance, "--gcs-port", port, "--params", tmp_path / "p.json",
                "--log-dir", tmp_path / "logs"])
    url = link_in(up.wait_line(f"ground station on http://127.0.0.1:{port}/", stream="out"))
    mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api_client_port(instance)}", source_system=250)
    assert mav.wait_heartbeat(timeout=TIMEOUT_S) is not None, up.text()
    heights = []
    session = zenoh_client()
    sub = session.declare_subscriber(schema.key(sysid, "state"),
                                     lambda s: heights.append(schema.decode_json(s.payload.to_bytes())["pos"][2]))
    page = open_page(browser, url)
    wait_text(page, f"vehicle {sysid} · AUTO.LOITER · disarmed")  # the HUD, fed over zenoh
    shrink_scene(page)  # nothing here looks at the 3D scene until the screenshot
    assert not mav.motors_armed()

    click(page, "Arm")
    deadline = time.monotonic() + TIMEOUT_S
    while not mav.motors_armed():  # seen by a client of its own, over MAVLink
        mav.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        assert time.monotonic() < deadline, up.text()
    wait_text(page, "arm: ACCEPTED")

    click(page, "Take off")
    deadline = time.monotonic() + TIMEOUT_S
    while not heights or heights[-1] < 2.0:  # the default take-off altitude on the page is 2.5 m
        time.sleep(0.2)
        assert time.monotonic() < deadline, (heights[-3:], up.text())
    wait_text(page, "· flying")
    ARTIFACTS.mkdir(exist_ok=True)
    restore_scene(page)
    page.screenshot(path=str(ARTIFACTS / "gcs-take-off.png"))
    assert (ARTIFACTS / "gcs-take-off.png").stat().st_size > 20_000
    sub.undeclare()
    session.close()
    page.close()
    mav.close()


def test_the_page_survives_a_vehicle_restart_and_warns_of_bad_telemetry(spawn, tmp_path, browser):
    instance, port = free_instance(), free_tcp_port()
    sysid = 1 + instance
    gcs = spawn(["gcs", "--port", port, "--select", sysid])
    url = link_in(gcs.wait_line(f"ground station on http://127.0.0.1:{port}/"))

    def vehicle():
        sim = spawn(["sitl", "--instance", instance, "--speed", "1"])
        core = spawn(["core", "--instance", instance, "--hover", "1.5", "--params", tmp_path / "p.json",
                      "--log-dir", tmp_path / "logs"])
        core.wait_line("telemetry on zenoh")
        return sim, core

    sim, core = vehicle()
    page = open_page(browser, url)
    wait_text(page, f"vehicle {sysid} · AUTO.LOITER · ARMED")
    shrink_scene(page)  # nothing here looks at the 3D scene until the screenshot
    # The pilot's view of the hovering vehicle: N, E, U; the horizon level; the 1 kHz samples of the plots'
    # window as a CSV.
    hud_position(page, (0.0, 0.0, 1.5), 0.3)
    horizon = page.locator("#fs-horizon").get_attribute("transform", timeout=TIMEOUT_S * 1000)
    roll, pitch_px = (float(c) for c in re.fullmatch(r"rotate\((\S+)\) translate\(0 (\S+)\)", horizon).groups())
    assert abs(roll) < 2.0 and abs(pitch_px) < 4.0, horizon  # level within 2° (2 px per degree of pitch)
    assert page.locator("#fs-alt-tape").get_attribute("data-value").startswith("1.")
    with page.expect_download(timeout=10_000) as got:
        click(page, "CSV of the shown window")
    assert got.value.suggested_filename == f"vehicle{sysid}-1khz.csv"
    lines = Path(got.value.path()).read_text().splitlines()
    assert lines[0] == ("t (s),thrust (N),tau_x (N*m),tau_y (N*m),tau_z (N*m),sigma_z (m),sigma_phi (rad),"
                        "sigma_theta (rad),sigma_psi (rad)"), lines[0]
    rows = [[float(c) for c in line.split(",")] for line in lines[1:]]
    steps = [round((b[0] - a[0]) * 1e6) for a, b in zip(rows, rows[1:], strict=False)]
    assert len(rows) >= 100 and all(s > 0 for s in steps), (len(rows), set(steps))
    run = best = 0
    for step in steps:  # the longest run of consecutive 1 ms samples
        run = run + 1 if step == 1000 else 0
        best = max(best, run)
    assert best >= 100, (len(rows), set(steps))
    assert all(2.0 < r[1] < 12.0 for r in rows), "a hover's thrust: about the weight of its 0.65 kg"
    core.signal(15)
    sim.signal(15)
    assert core.wait(TIMEOUT_S) == 0 and sim.wait(TIMEOUT_S) == 0
    wait_text(page, "telemetry lost")
    sim, core = vehicle()  # the same vehicle again: the page picks it up
    wait_text(page, "vehicle restarted 1×")
    wait_text(page, f"vehicle {sysid} · AUTO.LOITER · ARMED")
    # Bad payloads on the vehicle's keys: dropped, counted, and shown.
    session = zenoh_client()
    session.put(schema.key(sysid, "state"), b"{not json")
    session.put(schema.key(sysid, "status"), json.dumps({"v": 99, "t": 0}).encode())
    session.put(schema.key(sysid, "control/batch"), b"FSCB\x01")
    wait_text(page, "dropped telemetry: 2 malformed, 1 of an unknown schema version")
    wait_text(page, "telemetry ok")  # and the vehicle's own records still come in
    restore_scene(page)
    page.screenshot(path=str(ARTIFACTS / "gcs-restart.png"))
    session.close()
    page.close()
    assert gcs.running()
