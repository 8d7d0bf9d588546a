"""`flightstack gcs`: the ground station, a viser web page fed by zenoh telemetry that commands the vehicles
over MAVLink.

Every vehicle seen on zenoh is drawn in the 3D scene and listed; the selected one has the HUD, the live
plots (tracking error per axis, thrust and torques at the full 1 kHz rate so that chattering shows, σ per
channel) and the controls. The page binds to loopback unless told otherwise, and only a browser holding this
run's token, on the page's own origin, may use it (gcs/access.py); every text from outside is escaped before it
reaches the page's markdown (gcs/markup.py). A vehicle heard on zenoh but not on MAVLink is marked unverified.
It stays up across vehicle restarts and picks a vehicle up again when its telemetry returns.
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
import viser.uplot as uplot

from flightmath.geo import Home, geodetic_to_ned, ned_to_geodetic
from flightproto import telemetry as schema
from flightproto.mission_state import LABELS as MISSION_LABELS
from flightproto.zenoh_session import close_session, open_session
from gcs import markup
from gcs.access import PageAccess, page_token
from gcs.commands import VehicleLink
from gcs.feed import STALE_S, Feed
from gcs.instruments import hud_svg
from gcs.scene import VehicleModel, add_ground, plan_shapes
from gcs.webserver import start_page
from groundtools import planfile

FRAME_S = 0.05  # scene at 20 Hz
PANEL_S = 0.2  # HUD and plots at 5 Hz
FORGET_S = 60.0  # a vehicle silent this long leaves the list and the scene (it comes back when it speaks)
VERIFY_GRACE_S = 3.0  # a new link's time to hear the vehicle's first heartbeat before it is called unverified
FAST_PLOT_S = 2.0  # the full-rate plots show the last 2 s
RGB = ["#e6503c", "#3c78e6", "#28aa5a", "#c8961e"]


class PortTaken(OSError):
    pass


class GroundStation:
    def __init__(self, host: str = "127.0.0.1", port: int = 8080, connect=(), listen=(), mode: str = "peer",
                 out=None, select: int | None = None, vehicle_hosts: dict | None = None, token: str | None = None,
                 zenoh_config: str | None = None):
        self.out = out or sys.stderr
        self.feed = Feed(err=self.out)
        # zenoh's callbacks need the GIL to take a record in: let the page's work hand it over quickly.
        sys.setswitchinterval(5e-4)
        self.access = PageAccess(host, port, token or page_token())
        self.server, self.guard = start_page(self.access, label="flightstack ground station", out=self.out)
        if self.server.get_port() != port:  # viser moves to the next free port by itself; say so instead
            self.server.stop()
            raise PortTaken(f"TCP port {port} on {host} is taken (another ground station?); choose --port")
        self.url = self.access.url  # the token included: the page's only way in
        self.session = open_session(connect, listen, mode, config_file=zenoh_config)
        self._sub = self.session.declare_subscriber(f"{schema.PREFIX}/**", self.feed.on_sample)
        self.models: dict[int, VehicleModel] = {}
        self.links: dict[int, VehicleLink] = {}
        self.selected: int | None = None
        # where the vehicles' onboard MAVLink links are: {sysid: host}, None the default for the rest
        self.vehicle_hosts = vehicle_hosts or {}
        self._wanted = select  # shown first once it is seen
        self._reference: Home | None = None  # the page's frame: the first vehicle origin seen
        self.waypoints: list[tuple[float, float, float]] = []  # added on the page: north, east, up (m)
        self._shown = None  # (sysid, t, values, controller): the full-rate plots' window as last drawn
        self.frames = 0
        self.panel_updates = 0
        self.errors = 0
        self._running = True
        self._lock = threading.Lock()
        add_ground(self.server.scene)
        self._build_gui()

    # --- the page --------------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui = self.server.gui
        self.vehicle_menu = gui.add_dropdown("Vehicle", ["(none yet)"], initial_value="(none yet)")
        self.vehicle_menu.on_update(lambda _: self._select(self.vehicle_menu.value))
        self.hud = gui.add_markdown("waiting for telemetry on zenoh …")
        self.follow = gui.add_checkbox("Follow", False, hint="the camera follows the selected vehicle, keeping "
                                       "its distance and direction")
        with gui.add_folder("Commands"):
            self.arm_button = gui.add_button("Arm")
            self.disarm_button = gui.add_button("Disarm")
            self.takeoff_alt = gui.add_number("Take-off altitude (m)", 2.5, min=0.5, max=100.0, step=0.5)
            self.takeoff_button = gui.add_button("Take off")
            self.land_button = gui.add_button("Land")
            self.rtl_button = gui.add_button("Return (RTL)")
            self.hold_button = gui.add_button("Hold")
            self.mission_button = gui.add_button("Start mission")
        self.arm_button.on_click(lambda _: self._do(lambda link: link.arm()))
        self.disarm_button.on_click(lambda _: self._do(lambda link: link.disarm()))
        self.takeoff_button.on_click(lambda _: self._do(
            lambda link: link.takeoff(float(self.takeoff_alt.value), self._home_altitude())))
        self.land_button.on_click(lambda _: self._do(lambda link: link.land()))
        self.rtl_button.on_click(lambda _: self._do(lambda link: link.mode("RTL")))
        self.hold_button.on_click(lambda _: self._do(lambda link: link.mode("HOLD")))
        self.mission_button.on_click(lambda _: self._do(lambda link: link.start_mission()))
        with gui.add_folder("Mission", expand_by_default=False):
            self.plan_upload = gui.add_upload_button("Load .plan / WPL file")
            self.wp = gui.add_vector3("Waypoint N, E, U (m)", (5.0, 0.0, 3.0), step=0.5)
            self.add_wp_button = gui.add_button("Add waypoint")
            self.wp_list = gui.add_markdown("no waypoints added")
            self.send_wp_button = gui.add_button("Upload waypoints")
            self.clear_wp_button = gui.add_button("Clear list")
        self.plan_upload.on_upload(self._on_plan)
        self.add_wp_button.on_click(lambda _: self._add_waypoint())
        self.send_wp_button.on_click(lambda _: self._send_waypoints())
        self.clear_wp_button.on_click(lambda _: self._clear_waypoints())
        with gui.add_folder("Controller and gains", expand_by_default=False):
            self.controller_menu = gui.add_dropdown("Controller", ["ntsmc"], initial_value="ntsmc")
            self.controller_button = gui.add_button("Use this controller")
            self.param_name = gui.add_dropdown("Parameter", ["(fetch first)"], initial_value="(fetch first)")
            self.param_value = gui.add_number("Value", 0.0, step=0.001)
            self.param_button = gui.add_button("Set parameter")
            self.fetch_button = gui.add_button("Fetch parameters")
        self.controller_button.on_click(lambda _: self._set_controller())
        self.param_name.on_update(lambda _: self._show_param())
        self.param_button.on_click(lambda _: self._do(
            lambda link: link.set_param(self.param_name.value, float(self.param_value.value))))
        self.fetch_button.on_click(lambda _: self._do(lambda link: link.fetch_params()))
        self.log = gui.add_markdown("")
        with gui.add_folder("Plots"):
            t = np.zeros(1)
            self.error_plot = gui.add_uplot(
                (t, t, t, t, t), (uplot.Series(label="t (s)"), *[uplot.Series(label=n, stroke=c, width=1.5)
                                  for n, c in zip(("e_x m", "e_y m", "e_z m", "e_ψ rad"), RGB, strict=True)]),
                title="Tracking error", aspect=1.6)
            self.wrench_plot = gui.add_uplot(
                (t, t, t, t, t), (uplot.Series(label="t (s)"), *[uplot.Series(label=n, stroke=c, width=1.0)
                                  for n, c in zip(("T N", "τx N·m", "τy N·m", "τz N·m"), RGB, strict=True)]),
                title="Thrust and torques (1 kHz)", aspect=1.6)
            self.sigma_plot = gui.add_uplot(
                (t, t, t, t, t), (uplot.Series(label="t (s)"), *[uplot.Series(label=n, stroke=c, width=1.0)
                                  for n, c in zip(("σz", "σφ", "σθ", "σψ"), RGB, strict=True)]),
                title="Sliding variables (1 kHz)", aspect=1.6)
            self.csv_button = gui.add_button("CSV of the shown window")
        self.csv_button.on_click(self._send_csv)

    def _select(self, label: str) -> None:
        sysid = int(label.split()[-1]) if label.startswith("vehicle") else None
        with self._lock:
            self.selected = sysid

    def _home_altitude(self) -> float | None:
        home = self.feed.status(self.selected).get("home")
        return float(home[2]) if home else None

    def _link(self, sysid: int) -> VehicleLink:
        with self._lock:  # viser runs callbacks on a pool: two quick clicks must not make two links
            return self._make_link(sysid)

    def _make_link(self, sysid: int) -> VehicleLink:
        link = self.links.get(sysid)
        if link is None:
            host = self.vehicle_hosts.get(sysid, self.vehicle_hosts.get(None, "127.0.0.1"))
            instance = self.feed.status(sysid).get("instance")  # its ports: MAV_SYS_ID need not be 1 + instance
            link = self.links[sysid] = VehicleLink(sysid, host, out=self.out,
                                                   instance=instance if isinstance(instance, int) else None)
        return link

    def _do(self, action) -> None:
        sysid = self.selected
        if sysid is None:
            return
        action(self._link(sysid))

    def _set_controller(self) -> None:
        names = self.feed.status(self.selected).get("controllers") or []
        if self.controller_menu.value in names:
            self._do(lambda link: link.set_param("FS_CTRL", names.index(self.controller_menu.value)))

    def _show_param(self) -> None:
        link = self.links.get(self.selected) if self.selected else None
        if link and self.param_name.value in link.params:
            from flightproto.params_wire import from_wire

            value, ptype = link.params[self.param_name.value]
            self.param_value.value = from_wire(value, ptype)

    def _on_plan(self, event) -> None:
        f = self.plan_upload.value
        try:
            mission = planfile.parse(f.content.decode("utf-8", errors="replace"), f.name)
        except ValueError as e:
            self._say(f"cannot use {f.name}: {e}")
            return
        self._do(lambda link: link.upload(mission.items, f.name, plan=mission))

    def _add_waypoint(self) -> None:
        n, e, alt = (float(c) for c in self.wp.value)
        self.waypoints.append((n, e, alt))
        self.wp_list.content = "\n".join(f"{i}. N {p[0]:g} E {p[1]:g} U {p[2]:g} m"
                                         for i, p in enumerate(self.waypoints, 1))

    def _clear_waypoints(self) -> None:
        self.waypoints.clear()
        self.wp_list.content = "no waypoints added"

    def _send_waypoints(self) -> None:
        home = self.feed.status(self.selected).get("home")
        if not self.waypoints or home is None:
            self._say("add waypoints first" if not self.waypoints else "no home position from the vehicle yet")
            return
        items = waypoint_mission(self.waypoints, home)
        self._do(lambda link: link.upload(items, f"{len(self.waypoints)} waypoints"))

    def _say(self, text: str) -> None:
        link = self.links.get(self.selected) if self.selected else None
        if link:
            link.say(text)
        else:
            print(f"gcs: {text}", file=self.out, flush=True)

    # --- the loop --------------------------------------------------------------------------------------

    def run(self, duration_s: float | None = None) -> None:
        end = None if duration_s is None else time.monotonic() + duration_s
        next_panel = 0.0
        last = time.monotonic()
        while self._running and (end is None or time.monotonic() < end):
            now = time.monotonic()
            try:  # one bad frame must not take the page down (nor, under `up`, anything else)
                self.frame(now - last)
                if now >= next_panel:
                    next_panel = now + PANEL_S
                    self.panel()
            except Exception as e:
                self.errors += 1
                if self.errors == 1 or self.errors % 100 == 0:
                    print(f"gcs: drawing failed ({type(e).__name__}: {e}); {self.errors} so far", file=self.out,
                          flush=True)
            last = now
            time.sleep(max(0.0, FRAME_S - (time.monotonic() - now)))

    def stop(self) -> None:
        self._running = False

    def frame(self, dt: float) -> None:
        """The 3D scene of every vehicle."""
        heard = set(self.feed.sysids(FORGET_S))
        for sysid in self.feed.sysids():
            model = self.models.get(sysid)
            if sysid not in heard and sysid != self.selected:
                if model is not None:  # silent for a minute: out of the scene until it speaks again
                    model.show(False)
                continue
            pose = self.feed.pose(sysid)
            if pose is None:
                continue
            state, rotors, age = pose
            if model is None:
                model = self.models[sysid] = VehicleModel(self.server.scene, sysid)
                print(f"gcs: vehicle {sysid} seen", file=self.out, flush=True)
            model.show(True)
            model.pose(state, rotors if age < STALE_S else [0.0] * 4, dt)
            if sysid == self.selected and self.follow.value:
                self._follow(model.origin.position, state["pos"])
            if self.frames % 10 == 0:
                snap = self.feed.snapshot(sysid)
                model.place(self._offset((snap["status"] or {}).get("origin")))
                model.paths(snap["trail"], snap["ref_trail"])
                model.mission(snap["mission"])
                link = self.links.get(sysid)  # a vehicle never selected has no link: not checked yet
                fence, rally = link.plan_shown if link is not None else ((), ())  # what it accepted
                model.fence(plan_shapes(fence, rally, (snap["status"] or {}).get("origin")))
                model.marks(lost=age > STALE_S, mavlink=mavlink_state(link) if link is not None else "unchecked")
        self.frames += 1

    def _follow(self, origin, pos) -> None:
        """Every page's camera looks at the vehicle, from where it was relative to its old target."""
        target = np.asarray(origin, dtype=float) + np.asarray(pos, dtype=float)
        for client in self.server.get_clients().values():
            camera = client.camera
            try:
                look_at, position = np.array(camera.look_at), np.array(camera.position)
            except AssertionError:  # that page has not told its camera yet
                continue
            if np.linalg.norm(target - look_at) > 1e-3:
                camera.position = position + (target - look_at)  # moves its look_at along: the offset is kept

    def _offset(self, origin) -> tuple[float, float, float]:
        """Where a vehicle's local origin lies in the page's frame (NWU of the first origin seen)."""
        if not origin:
            return (0.0, 0.0, 0.0)
        here = Home(float(origin[0]), float(origin[1]), float(origin[2]))
        if self._reference is None:
            self._reference = here
        n, e, d = geodetic_to_ned(self._reference, here.lat_deg, here.lon_deg, here.alt_m)
        return (n, -e, -d)

    def panel(self) -> None:
        # Listed: the vehicles heard from in the last minute, and the one shown (a lost one stays until then).
        sysids = sorted(set(self.feed.sysids(FORGET_S)) | ({self.selected} if self.selected else set()))
        labels = [f"vehicle {s}" for s in sysids] or ["(none yet)"]
        if tuple(self.vehicle_menu.options) != tuple(labels):
            self.vehicle_menu.options = labels
        if self._wanted in sysids:
            self.selected, self._wanted = self._wanted, None
            self.vehicle_menu.value = f"vehicle {self.selected}"
        elif self.selected is None and sysids and self._wanted is None:
            self.vehicle_menu.value = labels[0]
            self.selected = sysids[0]
        if self.selected is None:
            return
        # The shown vehicle's link opens at once (not at its first command), so that the HUD can say whether it
        # answers on MAVLink. Only the shown ones: a link heartbeats its vehicle, and this page is not the only
        # ground station that may see every vehicle on zenoh.
        self._link(self.selected)
        snap = self.feed.snapshot(self.selected)
        if snap is None:
            return
        link = self.links.get(self.selected)
        self.hud.content = hud_text(snap, self.feed, link)
        if link is not None:  # the vehicle's words, parameter names, file names: text, never markup
            self.log.content = "  \n".join(markup.text(line) for line in reversed(list(link.log)[-8:]))
            names = sorted(link.params)
            if names and tuple(self.param_name.options) != tuple(names):
                self.param_name.options = names
        controllers = ((snap["status"] or {}).get("controllers")) or []
        if controllers and tuple(self.controller_menu.options) != tuple(controllers):
            self.controller_menu.options = controllers
        self._plots(snap)
        self.panel_updates += 1

    def _plots(self, snap: dict) -> None:
        e = snap["errors"]
        if len(e):
            self.error_plot.data = tuple(np.ascontiguousarray(e[:, i]) for i in range(5))
        t, v = snap["fast_t"], snap["fast_v"]
        if len(t):
            keep = t >= t[-1] - FAST_PLOT_S
            t, v = t[keep], v[keep]
            self.wrench_plot.data = (t, *(np.ascontiguousarray(v[:, i]) for i in range(4)))
            self.sigma_plot.data = (t, *(np.nan_to_num(v[:, 8 + i]) for i in range(4)))
            self._shown = (snap["sysid"], t, v, (snap["status"] or {}).get("controller"))

    def _send_csv(self, event) -> None:
        """The full-rate plots' samples in their shown window, as a CSV download to the page that asked."""
        shown = self._shown
        if event.client is None:
            return
        if shown is None:
            self._say("no full-rate samples shown yet")
            return
        sysid, t, v, controller = shown
        event.client.send_file_download(f"vehicle{sysid}-1khz.csv", window_csv(t, v, controller),
                                        save_immediately=True)

    def close(self) -> bool:
        """Stop the page and the links; False if the zenoh session would not close in time."""
        self._running = False
        for link in self.links.values():
            link.close()
        self.server.stop()
        try:
            self._sub.undeclare()
        except Exception:
            pass
        return close_session(self.session)


def _num(value, spec: str) -> str:
    """A number from a record, formatted; anything else (a record's fields are outside text) as escaped text."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return format(value, spec)
    return markup.text("?" if value is None else value)


def position_neu(pos) -> str:
    """A NWU position as north, east, up in metres (east = −y), as the waypoint fields ask for them."""
    n, w, u = (pos + [None] * 3)[:3] if isinstance(pos, list) else (None, None, None)
    east = -w if isinstance(w, (int, float)) and not isinstance(w, bool) else w
    return f"N {_num(n, '.2f')} E {_num(east, '.2f')} U {_num(u, '.2f')} m"


# The plotted full-rate series: (column in BATCH_FIELDS order, header with its SI unit). A sliding variable's
# unit is its controller's: σ = e + (1/c1)·sig(ė)^(p/q) (NTSMC) is in e's, σ = ė + λe (FOSMC, SOSMC) in ė's.
WRENCH_COLUMNS = ((0, "thrust (N)"), (1, "tau_x (N*m)"), (2, "tau_y (N*m)"), (3, "tau_z (N*m)"))
SIGMA_UNITS = {"ntsmc": ("m", "rad"), "fosmc": ("m/s", "rad/s"), "sosmc": ("m/s", "rad/s")}


def window_csv(t, v, controller) -> bytes:
    """Rows t (s) and every plotted 1 kHz series; empty fields where a series has no value (NaN)."""
    family = controller.split("-")[0] if isinstance(controller, str) else ""  # ntsmc-hga: ntsmc's σ
    lin, ang = SIGMA_UNITS.get(family, ("none: no sliding variables",) * 2 if family == "px4pid" else ("?", "?"))
    header = ["t (s)", *(h for _, h in WRENCH_COLUMNS)] + [
        f"{name} ({lin if name == 'sigma_z' else ang})" for name in ("sigma_z", "sigma_phi", "sigma_theta",
                                                                    "sigma_psi")]
    cols = [c for c, _ in WRENCH_COLUMNS] + [8, 9, 10, 11]
    out = [",".join(header)]
    for k in range(len(t)):
        row = [f"{t[k]:.6f}"] + ["" if not np.isfinite(v[k, c]) else format(float(v[k, c]), ".9g") for c in cols]
        out.append(",".join(row))
    return ("\n".join(out) + "\n").encode()


def mavlink_state(link: VehicleLink | None) -> str:
    """"heard" (its heartbeat on MAVLink lately), "waiting" (a new link), or "unverified" (heard on zenoh only)."""
    if link is None:
        return "waiting"
    heard = link.heard_s()
    if heard is not None and heard <= STALE_S:
        return "heard"
    return "waiting" if heard is None and time.monotonic() - link.opened < VERIFY_GRACE_S else "unverified"


def hud_text(snap: dict, feed: Feed, link: VehicleLink | None = None) -> str:
    """The selected vehicle's HUD, as markdown: every value from a record goes through markup.text or _num."""
    t = markup.text
    state, status = snap["state"] or {}, snap["status"] or {}
    pos = state.get("pos") or [0.0, 0.0, 0.0]
    age = snap["age_s"]
    lost = age > STALE_S
    battery = status.get("battery") or {}
    lines = [
        hud_svg(state) + "\n",  # an HTML block of its own (it ends at the blank line the join makes)
        f"**vehicle {snap['sysid']}** · **{t(status.get('mode', '?'))}** · "
        f"{'**ARMED**' if status.get('armed') else 'disarmed'} · {'landed' if status.get('landed') else 'flying'}",
        f"altitude {_num(pos[2], '.2f')} m · speed {_num(state.get('speed', 0.0), '.2f')} m/s · position "
        f"{position_neu(pos)}",
        f"battery {_num(battery.get('percent'), 'g')} % ({_num(battery.get('voltage', 0.0), '.2f')} V) · telemetry "
        f"{'lost' if lost else 'ok'} ({age:.1f} s) · controller {t(status.get('controller', '?'))}",
        f"tick rate {_num(status.get('tick_rate_hz', 0.0), '.0f')} Hz · real-time factor "
        f"{_num(status.get('rtf', 0.0), '.2f')}× · overruns {_num(status.get('overruns', 0), 'g')} · dropped "
        f"{_num(status.get('telemetry_dropped', 0), 'g')}",
    ]
    verified = mavlink_state(link)
    where = t(link.where) if link is not None else "its onboard link"
    if verified == "heard":
        lines.append(f"MAVLink: heartbeat heard on {where}" + (" (signed)" if link.signing else ""))
    elif verified == "waiting":
        lines.append(f"MAVLink: waiting for a heartbeat on {where}")
    elif not lost:  # zenoh speaks for this sysid, MAVLink does not: anyone on the machine may publish on zenoh
        lines.append(f"⚠ **unverified: heard on zenoh only** — no MAVLink heartbeat from sysid {snap['sysid']} on "
                     f"{where}")
    m = snap["mission"]
    if m and m.get("total"):
        state = m.get("state")
        label = MISSION_LABELS.get(state, state) if isinstance(state, int) else state
        lines.append(f"mission item {_num(m.get('current'), 'g')} of {_num(m['total'], 'g')} ({t(label)})")
    if feed.malformed or feed.unknown_version:
        lines.append(f"⚠ dropped telemetry: {feed.malformed} malformed, {feed.unknown_version} of an unknown "
                     f"schema version")
    if snap["restarts"]:
        lines.append(f"vehicle restarted {snap['restarts']}×")
    events = snap["events"][-3:]
    if events:
        lines.append("  \n".join(f"› {t(text)}" for _, text, _ in reversed(events)))
    return "  \n".join(lines)


def waypoint_mission(points, home) -> list:
    """Waypoints added on the page (north, east, altitude above home, m) → a take-off and the waypoints in
    GLOBAL_RELATIVE_ALT_INT, through the vehicle's home (lat, lon, alt)."""
    from pymavlink.dialects.v20 import common as M

    frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    origin = Home(float(home[0]), float(home[1]), float(home[2]))
    x, y = planfile.x_y_as_int(frame, origin.lat_deg, origin.lon_deg, "home")
    items = [planfile.MissionItem(M.MAV_CMD_NAV_TAKEOFF, frame, param4=float("nan"), x=x, y=y, z=float(points[0][2]))]
    for k, (n, e, alt) in enumerate(points, 1):
        lat, lon, _ = ned_to_geodetic(origin, n, e, 0.0)
        x, y = planfile.x_y_as_int(frame, lat, lon, f"waypoint {k}")
        items.append(planfile.MissionItem(M.MAV_CMD_NAV_WAYPOINT, frame, param4=float("nan"), x=x, y=y, z=float(alt)))
    return items

