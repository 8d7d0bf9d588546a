"""The ground station's controls in a real browser (Debian's chromium driven by Playwright), against a real
vehicle (`flightstack up`), each checked by clients of their own: a pymavlink client on the vehicle's API
link and a zenoh client.

One vehicle for every check: set a parameter (and have an out-of-range value refused), choose the controller,
load a .plan file, add waypoints on the page, upload and fly them, then Return, Hold and Land.
"""

import math
import re
import threading
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from sim_instances import free_instance
from test_gcs_browser import (  # noqa: F401 (browser: the fixture)
    ARTIFACTS,
    browser,
    check_follow,
    click,
    free_tcp_port,
    hud_position,
    link_in,
    open_page,
    restore_scene,
    sent,
    shrink_scene,
    wait_text,
    zenoh_client,
)

from flightmath.geo import Home, geodetic_to_ned, ned_to_geodetic
from flightproto import telemetry as schema
from flightproto.ports import api_client_port
from groundtools import planfile
from groundtools.missionclient import MissionClient, connect

TIMEOUT_S = 30.0


class Watch:
    """What the vehicle says on its API link (MAVLink, read by a thread of its own so that nothing waits in the
    socket's buffer while the browser is driven) and on zenoh, gathered as it comes."""

    def __init__(self, instance: int, up):
        self.sysid = 1 + instance
        self.up = up
        self.mav = connect(f"udpin:127.0.0.1:{api_client_port(instance)}", source_system=250)
        self.heartbeat = None
        self.reached: set[int] = set()
        self.current = None  # the last MISSION_CURRENT
        self.params: dict[str, float] = {}
        self.status: dict | None = None
        self.io = threading.Lock()  # the reader's, or a mission transfer's
        self._running = True
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.session = zenoh_client()
        self.sub = self.session.declare_subscriber(schema.key(self.sysid, "status"), self._on_status)

    def _on_status(self, sample) -> None:
        self.status = schema.decode_json(sample.payload.to_bytes())

    def _read(self) -> None:
        while self._running:
            with self.io:
                m = self.mav.recv_match(blocking=True, timeout=0.05)
            if m is not None:
                self.observe(m)

    def observe(self, m) -> None:
        if m.get_srcSystem() != self.sysid:
            return
        t = m.get_type()
        if t == "HEARTBEAT":
            self.heartbeat = m
        elif t == "MISSION_ITEM_REACHED":
            self.reached.add(m.seq)
        elif t == "MISSION_CURRENT":
            self.current = m
        elif t == "PARAM_VALUE":
            self.params[m.param_id] = m.param_value

    def until(self, predicate, what: str, timeout_s: float = TIMEOUT_S):
        deadline = time.monotonic() + timeout_s
        while not (value := predicate()):
            assert time.monotonic() < deadline, f"timed out waiting for {what}\n{self.up.text()}"
            time.sleep(0.02)
        return value

    def mode(self) -> str | None:
        return mavutil.mode_string_v10(self.heartbeat) if self.heartbeat is not None else None

    def armed(self) -> bool:
        return self.heartbeat is not None and bool(self.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def param(self, name: str) -> float:
        """Asked of the vehicle on this link, not the page's."""
        self.params.pop(name, None)
        with self.io:
            self.mav.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
        self.until(lambda: name in self.params, f"PARAM_VALUE {name}", 5.0)
        return self.params[name]

    def download(self) -> list[planfile.MissionItem]:
        with self.io:
            return MissionClient(self.mav, self.sysid, observer=self.observe).download()

    def close(self) -> None:
        self._running = False
        self._reader.join(2.0)
        self.sub.undeclare()
        self.session.close()
        self.mav.close()


def choose(page, label: str, option: str) -> None:
    """A viser dropdown (a searchable Mantine Select): type into it, pick the option."""
    box = page.get_by_label(label, exact=True)
    with sent(page, option):
        box.fill(option)
        page.get_by_role("option", name=option, exact=True).click(force=True)  # as a button: see click()


def open_folder(page, title: str) -> None:
    page.get_by_text(title, exact=True).click(force=True)  # forced, as a button: see click()


def set_vector(page, label: str, values, was) -> None:
    """A viser vector input: the label names its first field, the others are in the same row; only the
    fields that change are typed in."""
    fields = page.get_by_label(label, exact=True).locator("xpath=ancestor::*[count(.//input)>=3][1]//input")
    assert fields.count() == 3
    with sent(page, list(values)):
        for i, (v, old) in enumerate(zip(values, was, strict=True)):
            if v != old:
                fields.nth(i).fill(f"{v:g}")


def near(home: Home, item: planfile.MissionItem, n: float, e: float, alt: float) -> bool:
    lat, lon = item.x * 1e-7, item.y * 1e-7
    dn, de, _ = geodetic_to_ned(home, lat, lon, home.alt_m)
    return math.hypot(dn - n, de - e) < 0.05 and abs(item.z - alt) < 1e-3


def test_the_pages_controls_command_the_vehicle(spawn, tmp_path, browser):  # noqa: F811
    instance, port = free_instance(), free_tcp_port()
    sysid = 1 + instance
    up = spawn(["up", "--speed", "1", "--instance", instance, "--gcs-port", port, "--params", tmp_path / "p.json",
                "--log-dir", tmp_path / "logs"])
    url = link_in(up.wait_line(f"ground station on http://127.0.0.1:{port}/", stream="out"))
    up.wait_line("telemetry on zenoh")
    v = Watch(instance, up)
    page = None
    try:
        v.until(lambda: v.heartbeat and v.status, "a heartbeat and a zenoh status record")
        page = open_page(browser, url)
        wait_text(page, f"vehicle {sysid} · AUTO.LOITER · disarmed")
        shrink_scene(page)
        open_folder(page, "Plots")  # folded away: redrawing 1 kHz plots slows the browser down most

        # --- parameters: fetched, one chosen and set; an out-of-range value refused ------------------------
        open_folder(page, "Controller and gains")
        click(page, "Fetch parameters")
        page.get_by_text(re.compile(r"\d\d+ parameters")).first.wait_for(timeout=TIMEOUT_S * 1000)
        assert v.param("MPC_XY_CRUISE") == 5.0
        choose(page, "Parameter", "MPC_XY_CRUISE")
        value = page.get_by_label("Value", exact=True)
        # the page fills in the vehicle's value: wait for it, or it would overwrite ours
        page.wait_for_function("e => e.value === '5'", arg=value.element_handle(), timeout=10_000)
        for typed, said, now in (("8", "MPC_XY_CRUISE = 8", 8.0),  # its range is 0.5 … 20 m/s
                                 ("50", "MPC_XY_CRUISE = 8 (kept; 50 refused)", 8.0)):
            with sent(page, float(typed)):
                value.fill(typed)
            click(page, "Set parameter")
            wait_text(page, said)
            assert v.param("MPC_XY_CRUISE") == now  # over MAVLink, asked on the API link

        # --- the controller ---------------------------------------------------------------------------------
        assert v.status["controller"] == "ntsmc", v.status
        choose(page, "Controller", "fosmc")
        click(page, "Use this controller")
        v.until(lambda: v.status["controller"] == "fosmc", "the zenoh status to say fosmc")
        wait_text(page, "FS_CTRL = 2")
        wait_text(page, "controller fosmc")  # the HUD

        # --- a .plan file loaded on the page ----------------------------------------------------------------
        home = Home(*(float(c) for c in v.status["home"]))
        open_folder(page, "Mission")
        plan_points = [(6.0, -2.0, 4.0), (1.0, 5.0, 3.5), (-3.0, 0.0, 4.5)]
        plan_items = []
        for n, e, alt in plan_points:
            lat, lon, _ = ned_to_geodetic(home, n, e, 0.0)
            plan_items.append(planfile.MissionItem(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                   x=round(lat * 1e7), y=round(lon * 1e7), z=alt))
        plan = tmp_path / "square.plan"
        planfile.save(plan, planfile.Mission(plan_items, home=(home.lat_deg, home.lon_deg, home.alt_m)))
        upload = page.get_by_role("button", name="Load .plan / WPL file", exact=True)
        page.locator(f"[id='file_upload_{upload.get_attribute('id')}']").set_input_files(str(plan))
        wait_text(page, "square.plan: 3 items uploaded")
        got = v.download()
        assert len(got) == 3 and all(near(home, it, *p) for it, p in zip(got, plan_points, strict=True)), got
        v.until(lambda: v.current is not None and v.current.total == 3, "MISSION_CURRENT total 3")

        # --- waypoints added on the page, uploaded and flown ------------------------------------------------
        click(page, "Arm")
        v.until(v.armed, "the vehicle armed")
        points, was = [(4.0, 0.0, 3.0), (4.0, 3.0, 3.5)], (5.0, 0.0, 3.0)  # the page's first is (5, 0, 3)
        for p in points:
            set_vector(page, "Waypoint N, E, U (m)", p, was)
            was = p
            click(page, "Add waypoint")
            wait_text(page, f"N {p[0]:g} E {p[1]:g} U {p[2]:g} m")  # a markdown list: its numbers are drawn
        click(page, "Upload waypoints")
        wait_text(page, "2 waypoints: 3 items uploaded")
        got = v.download()  # a take-off and the two waypoints
        assert [it.command for it in got] == [M.MAV_CMD_NAV_TAKEOFF] + [M.MAV_CMD_NAV_WAYPOINT] * 2, got
        assert abs(got[0].z - points[0][2]) < 1e-3, got[0]
        assert all(near(home, it, *p) for it, p in zip(got[1:], points, strict=True)), got
        v.reached.clear()
        click(page, "Start mission")
        v.until(lambda: v.mode() == "MISSION", "HEARTBEAT mode MISSION", 10.0)  # mavutil's names for PX4's
        wait_text(page, "start mission: ACCEPTED")
        v.until(lambda: v.current is not None and v.current.mission_state == M.MISSION_STATE_COMPLETE,
                "MISSION_CURRENT mission_state COMPLETE")
        assert v.reached == {0, 1, 2}, v.reached
        assert v.current.total == 3
        wait_text(page, "of 3 (complete)")  # the HUD
        # Held at the last waypoint, 3 m east (y = −3 in the vehicle's NWU): the HUD says N 4 E 3 U 3.5, and the
        # camera, told to follow, looks at it there (the page's scene is NWU).
        hud_position(page, points[-1], 0.3)
        restore_scene(page)
        check_follow(page, (points[-1][0], -points[-1][1], points[-1][2]))
        shrink_scene(page)

        # --- Return, Hold, Land ------------------------------------------------------------------------------
        for button, mode in (("Return (RTL)", "RTL"), ("Hold", "LOITER"), ("Land", "LAND")):
            assert v.mode() != mode, (button, v.mode())
            click(page, button)
            v.until(lambda m=mode: v.mode() == m, f"HEARTBEAT mode {mode} after {button}", 10.0)
            v.until(lambda m=mode: v.status["mode"] == f"AUTO.{m}", f"zenoh status mode AUTO.{mode}", 5.0)
        wait_text(page, "land: ACCEPTED")
    except BaseException:
        if page is not None:
            ARTIFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "gcs-controls-failed.png"))
        raise
    finally:
        if page is not None:
            page.close()
        v.close()
