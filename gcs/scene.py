"""The 3D scene: ground grid and home, and per vehicle a quadrotor posed by its attitude with spinning
rotors and body axes, its flown trail, its reference path, its mission, and the geofence and rally points of the
plan loaded for it (inclusion areas green, exclusion areas red, rally points blue).

Positions come in the local NWU frame of home (x north, y west, z up) — viser's world frame is z-up too,
so they are drawn as they are. Rotors: 1 and 3 on the body ±x arm, 2 and 4 on ±y (flightmath.airframe).
"""

from __future__ import annotations

import math

import numpy as np

from flightmath.frames import ned_to_nwu
from flightmath.geo import Home, geodetic_to_ned
from groundtools.planfile import fence_areas

ARM_M = 0.23
ROTOR_R = 0.11
COLORS = [(230, 80, 60), (60, 120, 230), (40, 170, 90), (200, 150, 30), (150, 80, 200), (40, 170, 180)]
SPIN_VISUAL = 0.02  # drawn rotor turns per radian of the real rotor: a turning, not a blur
INCLUSION_COLOR, EXCLUSION_COLOR, RALLY_COLOR = (40, 190, 80), (220, 50, 50), (70, 140, 250)
FENCE_Z_M = 0.05  # fences are drawn just above the ground: they bound the horizontal position
CIRCLE_SEGMENTS = 64


def color_of(sysid: int) -> tuple[int, int, int]:
    return COLORS[(sysid - 1) % len(COLORS)]


def _rot_z(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


class VehicleModel:
    def __init__(self, scene, sysid: int):
        self.scene, self.sysid = scene, sysid
        color = color_of(sysid)
        # Everything of one vehicle hangs under /fleet/<sysid>, placed at its local origin's offset from the
        # page's reference, so a fleet with homes apart is drawn apart.
        self.base = f"/fleet/{sysid}"
        self.origin = scene.add_frame(self.base, show_axes=False)
        root = f"{self.base}/body"
        self.root = root
        self.body = scene.add_frame(root, axes_length=0.35, axes_radius=0.012)  # body axes: FLU, red = forward
        scene.add_box(f"{root}/hull", color=color, dimensions=(0.14, 0.14, 0.06))
        scene.add_box(f"{root}/arm_x", color=(60, 60, 60), dimensions=(2 * ARM_M, 0.025, 0.02))
        scene.add_box(f"{root}/arm_y", color=(60, 60, 60), dimensions=(0.025, 2 * ARM_M, 0.02))
        self.rotors = []
        for i, (x, y) in enumerate(((ARM_M, 0.0), (0.0, ARM_M), (-ARM_M, 0.0), (0.0, -ARM_M))):
            hub = scene.add_frame(f"{root}/rotor{i + 1}", show_axes=False, position=(x, y, 0.04))
            scene.add_cylinder(f"{root}/rotor{i + 1}/disc", radius=ROTOR_R, height=0.004, color=(30, 30, 30),
                               opacity=0.35, wxyz=(math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0))
            scene.add_box(f"{root}/rotor{i + 1}/blade", color=(20, 20, 20), dimensions=(2 * ROTOR_R, 0.02, 0.006))
            self.rotors.append(hub)
        self.label = scene.add_label(f"{root}/label", f"vehicle {sysid}", position=(0.0, 0.0, 0.25))
        self._angles = [0.0] * 4
        self._trail = self._ref = self._mission = None
        self._mission_key = None
        self._fence: list = []  # the plan's fence and rally handles
        self._fence_key = None
        self._marks = (False, "")  # (telemetry lost, what MAVLink says): the label as last drawn
        self._visible = True

    def show(self, visible: bool) -> None:
        if visible != self._visible:
            self._visible = visible
            self.origin.visible = visible

    def place(self, offset_nwu) -> None:
        self.origin.position = tuple(float(c) for c in offset_nwu)

    def marks(self, lost: bool, mavlink: str) -> None:
        """The label says when its telemetry stopped, and what MAVLink says of it (gcs.app.mavlink_state, or
        "unchecked": a vehicle never shown has no link, so nothing yet vouches that zenoh speaks for it)."""
        if (lost, mavlink) != self._marks:
            self._marks = (lost, mavlink)
            note = {"unverified": " (unverified: heard on zenoh only)",
                    "unchecked": " (not checked on MAVLink yet: select it)"}.get(mavlink, "")
            self.label.text = f"vehicle {self.sysid}" + (" (telemetry lost)" if lost else note)

    def pose(self, state: dict, rotors_radps, dt: float) -> None:
        self.body.position = tuple(state["pos"])
        self.body.wxyz = tuple(state["quat"])
        for i, hub in enumerate(self.rotors):
            spin = 1.0 if i % 2 == 0 else -1.0  # 1, 3 turn one way, 2, 4 the other
            turn = spin * rotors_radps[i] * dt * SPIN_VISUAL * 2 * math.pi
            self._angles[i] = (self._angles[i] + turn) % (2 * math.pi)
            hub.wxyz = _rot_z(self._angles[i])

    def paths(self, trail: np.ndarray, ref: np.ndarray) -> None:
        self._trail = self._polyline(f"{self.base}/flown", trail, color_of(self.sysid), self._trail)
        self._ref = self._polyline(f"{self.base}/reference", ref, (120, 120, 120), self._ref)

    def _polyline(self, name: str, points: np.ndarray, color, handle):
        if len(points) < 2:
            return handle
        segments = np.stack([points[:-1], points[1:]], axis=1).astype(np.float32)
        if handle is not None:
            handle.remove()
        return self.scene.add_line_segments(name, segments, color, thickness=2.0, thickness_units="screen")

    def mission(self, mission: dict | None) -> None:
        key = None if mission is None else (mission.get("total"), mission.get("current"), repr(mission.get("items")))
        if key == self._mission_key:
            return
        self._mission_key = key
        if self._mission is not None:
            for h in self._mission:
                h.remove()
        self._mission = []
        if not mission:
            return
        points = []
        for it in mission.get("items", []):
            if it.get("pos") is None or it["pos"][2] is None:
                continue
            p = tuple(float(c) for c in it["pos"])
            points.append(p)
            current = it["seq"] == mission.get("current")
            self._mission.append(self.scene.add_icosphere(
                f"{self.base}/mission/wp{it['seq']}", radius=0.12 if current else 0.08,
                color=(250, 200, 0) if current else (250, 140, 0), position=p))
            # the label is the sphere's child: it goes when the sphere goes
            self.scene.add_label(f"{self.base}/mission/wp{it['seq']}/label", f"{it['seq']} {it['kind']}",
                                 position=(0.0, 0.0, 0.15))
        if len(points) >= 2:
            pts = np.array(points, dtype=np.float32)
            self._mission.append(self.scene.add_line_segments(
                f"{self.base}/mission/legs", np.stack([pts[:-1], pts[1:]], axis=1), (250, 140, 0),
                thickness=1.5, thickness_units="screen"))


    def fence(self, shapes: dict | None) -> None:
        """The plan's geofence and rally points (`plan_shapes`), redrawn only when they change."""
        key = repr(shapes)
        if key == self._fence_key:
            return
        self._fence_key = key
        for h in self._fence:
            h.remove()
        self._fence = []
        if not shapes:
            return
        for k, (inclusion, loop) in enumerate(shapes["polygons"] + shapes["circles"]):
            pts = np.asarray(loop, dtype=np.float32)
            self._fence.append(self.scene.add_line_segments(
                f"{self.base}/fence/area{k}", np.stack([pts[:-1], pts[1:]], axis=1),
                INCLUSION_COLOR if inclusion else EXCLUSION_COLOR, thickness=2.5, thickness_units="screen"))
        for k, p in enumerate(shapes["rally"]):
            self._fence.append(self.scene.add_icosphere(f"{self.base}/fence/rally{k}", radius=0.15,
                                                        color=RALLY_COLOR, position=tuple(p)))
            self.scene.add_label(f"{self.base}/fence/rally{k}/label", f"rally {k + 1}", position=(0.0, 0.0, 0.2))


def _nwu(origin: Home, lat: float, lon: float, up: float) -> tuple[float, float, float]:
    x, y, _ = ned_to_nwu(geodetic_to_ned(origin, lat, lon, origin.alt_m))
    return (float(x), float(y), float(up))


def plan_shapes(fence_items: list, rally_items: list, origin) -> dict | None:
    """A plan's FENCE and RALLY items (groundtools.planfile) as what the scene draws, in the vehicle's local NWU
    frame (`origin`: its lat, lon, alt): closed loops per polygon and circle (inclusion?, points) and rally points
    (altitude above home). None when there is nothing to draw or no origin yet."""
    if origin is None or not (fence_items or rally_items):
        return None
    o = Home(float(origin[0]), float(origin[1]), float(origin[2]))
    polygons, circles = [], []
    for area in fence_areas(fence_items):
        if area[0] == "polygon":
            loop = [_nwu(o, lat, lon, FENCE_Z_M) for lat, lon in area[2]]
            polygons.append((area[1], loop + loop[:1]))
        else:
            cx, cy, _ = _nwu(o, *area[2], FENCE_Z_M)
            r = float(area[3])
            circles.append((area[1], [(cx + r * math.cos(a), cy + r * math.sin(a), FENCE_Z_M)
                                      for a in np.linspace(0.0, 2 * math.pi, CIRCLE_SEGMENTS + 1)]))
    rally = [_nwu(o, it.x / 1e7, it.y / 1e7, it.z) for it in rally_items]
    return {"polygons": polygons, "circles": circles, "rally": rally}


def add_ground(scene) -> None:
    scene.add_grid("/ground", width=60.0, height=60.0, plane="xy", cell_size=1.0, section_size=5.0)
    scene.add_frame("/home", axes_length=0.6, axes_radius=0.015)  # NWU: red north, green west, blue up
    scene.add_label("/home/label", "home", position=(0.0, 0.0, 0.05))
