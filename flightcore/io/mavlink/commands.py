"""COMMAND_LONG and COMMAND_INT: `{MAV_CMD: handler}`, each turning a command into a commander request (or a
stream or mission change) and a MAV_RESULT. Every command gets exactly one COMMAND_ACK, whatever its parameters: a
refusal the commander decides is said by the commander itself (its event), any other refusal is said here as a
STATUSTEXT warning, and a handler that fails is FAILED, said as an ERROR and counted (`failed`) — never a lost ACK.
SET_MESSAGE_INTERVAL's refusal is FAILED too, as PX4 answers it (the `failed` count tells the two apart).

Targets are checked against the vehicle's bounds (flightcore.nav.bounds) before the commander sees them, so a
refused command changes nothing: the vehicle goes on flying what it flew. A parameter's NaN keeps the meaning PX4
gives it ("keep the current one"); infinities, out-of-range numbers and places beyond home's limits or the
geofence are DENIED, as PX4 answers a command with invalid parameters.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from pymavlink.dialects.v20 import common as M

from flightcore.io.mavlink import identity
from flightcore.io.mavlink.streams import NAMES_BY_ID
from flightcore.nav import bounds, failures, geofence
from flightcore.nav import orbit as orbits
from flightcore.nav.commander import Arm, ChangeSpeed, Disarm, Event, Orbit, Reposition, SetHome, SetMode, Takeoff
from flightmath.frames import ned_to_nwu, wrap_pi, yaw_ned_to_nwu
from flightmath.geo import Home, geodetic_to_ned
from flightproto.modes import Mode, mode_from_px4
from flightproto.statustext import Severity

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: arm or disarm whatever the checks say
ACCEPTED, DENIED, UNSUPPORTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED
FAILED = M.MAV_RESULT_FAILED
CHANGE_MODE = M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE  # DO_REPOSITION param2's one bit (PX4 takes nothing else)


class CommandArgs(NamedTuple):
    """A command's seven parameters; COMMAND_INT's x and y are degrees·1e7 in global frames."""

    p1: float
    p2: float
    p3: float
    p4: float
    x: float
    y: float
    z: float
    is_int: bool

    @classmethod
    def of(cls, msg) -> CommandArgs:
        if msg.get_type() == "COMMAND_INT":
            return cls(msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z, True)
        return cls(msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7, False)

    def lat_lon(self) -> tuple[float, float]:
        """Degrees; COMMAND_INT's x = y = INT32_MAX is "unset", NaN as COMMAND_LONG has it (PX4)."""
        if not self.is_int:
            return self.x, self.y
        if bounds.unset_xy(self.x, self.y):
            return math.nan, math.nan
        return self.x / 1e7, self.y / 1e7


Result = tuple[int, str]  # (MAV_RESULT, the reason to say, or "")


# REQUEST_MESSAGE's param1 → the messages that answer it (identity.py), PX4's way.
IDENTITY_MESSAGES = {
    identity.PROTOCOL_VERSION_ID: lambda c, p: [identity.protocol_version()],
    identity.AVAILABLE_MODES_ID: lambda c, p: identity.available_modes(round(p.p2) if math.isfinite(p.p2) else -1),
    identity.CURRENT_MODE_ID: lambda c, p: [identity.current_mode(c.commander.status.mode)],
}


class Commands:
    def __init__(self, commander, origin: Home, takeoff_alt: Callable[[], float], latest: Callable, streams,
                 missions, broadcast: Callable[[str], bool], say: Callable[[str, Severity], None]):
        """`takeoff_alt()`: MIS_TAKEOFF_ALT now; `latest()`: the last tick's record (or None);
        `broadcast(name) -> bool` sends a message on every link."""
        self.commander, self.origin, self.takeoff_alt, self.latest = commander, origin, takeoff_alt, latest
        self.streams, self.missions, self.broadcast, self.say = streams, missions, broadcast, say
        self.failed = 0  # handlers that raised (a bug): each still got its ACK, FAILED
        self.asking = None  # the link of the command being handled
        self.handlers: dict[int, Callable[[CommandArgs], Result]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            M.MAV_CMD_NAV_TAKEOFF: self.takeoff,
            M.MAV_CMD_NAV_LAND: lambda p: self._decided(SetMode(Mode.AUTO_LAND)),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p: self._decided(SetMode(Mode.AUTO_RTL)),
            M.MAV_CMD_DO_REPOSITION: self.reposition,
            M.MAV_CMD_DO_ORBIT: self.orbit,
            M.MAV_CMD_NAV_LOITER_UNLIM: self.loiter_unlim,
            M.MAV_CMD_DO_SET_HOME: self.set_home,
            M.MAV_CMD_DO_CHANGE_SPEED: self.change_speed,
            M.MAV_CMD_MISSION_START: self.mission_start,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self.set_mission_current,
            M.MAV_CMD_DO_SET_MODE: self.set_mode,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p: self._sent("AUTOPILOT_VERSION", p),
            M.MAV_CMD_REQUEST_PROTOCOL_VERSION: lambda p: self._answer([identity.protocol_version()]),
            M.MAV_CMD_INJECT_FAILURE: self.inject_failure,
        }

    def handle(self, link, msg) -> None:
        """The router's handler for COMMAND_LONG and COMMAND_INT: one ACK, whatever happens."""
        self.asking = link  # where a handler's own answer goes (GET_MESSAGE_INTERVAL's MESSAGE_INTERVAL)
        severity = Severity.WARNING
        try:
            result, reason = self.result_of(msg)
        except Exception as e:  # a handler's bug: the client still gets its answer, and we hear of it
            self.failed += 1
            result, reason = FAILED, f"command {msg.command} failed: {type(e).__name__}: {e}"
            severity = Severity.ERROR
        link.send(link.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        if reason and result != ACCEPTED:
            self.say(reason, severity)

    def result_of(self, msg) -> Result:
        handler = self.handlers.get(msg.command)
        if handler is None:
            return UNSUPPORTED, ""
        if msg.get_type() == "COMMAND_INT" and bounds.nan_as_int_xy(msg.x, msg.y):
            return DENIED, f"command {msg.command}: x and y are a NaN's bits sent as integers"  # as PX4 refuses
        return handler(CommandArgs.of(msg))

    def limits(self) -> bounds.Limits:
        """Home and the geofence as the vehicle has them now."""
        s = self.commander.settings
        return bounds.Limits(self.commander.home, s.fence_radius_m, s.fence_height_m)

    def _decided(self, request) -> Result:
        d = self.commander.handle(request)  # the commander says why, as its event
        return (ACCEPTED if d.accepted else DENIED), ""

    # --- the commands ----------------------------------------------------------------------------------

    def arm_disarm(self, p: CommandArgs) -> Result:
        force = math.isfinite(p.p2) and int(p.p2) == FORCE_MAGIC
        if p.p1 not in (0, 1):
            return DENIED, f"arm/disarm: param1 must be 0 or 1, got {p.p1}"
        return self._decided(Arm(force) if p.p1 == 1 else Disarm(force))

    def takeoff(self, p: CommandArgs) -> Result:
        """param7 the altitude AMSL; NaN: MIS_TAKEOFF_ALT above home. Either within the vehicle's ceiling."""
        if math.isnan(p.z):
            alt = self.takeoff_alt()
        elif math.isfinite(p.z):
            alt = p.z - self.origin.alt_m
        else:
            return DENIED, f"take-off refused: altitude {p.z} m is not a finite number"
        problem = bounds.altitude(alt, self.limits(), bounds.TAKEOFF_MIN_M)
        if problem:
            return DENIED, f"take-off refused: {problem}"
        return self._decided(Takeoff(alt))

    def reposition(self, p: CommandArgs) -> Result:
        """As PX4's navigator reads DO_REPOSITION: lat/lon NaN (or COMMAND_INT's INT32_MAX) stay where the vehicle
        is horizontally, altitude NaN at its height, yaw NaN on its heading, speed NaN or ≤ 0 at the cruise speed
        — all NaN holds here (QGroundControl's Pause). What is given is checked; what is kept is where it is.
        param2 must be MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, as PX4's commander takes it (Commander.cpp: without
        the bit, or with any other, UNSUPPORTED); then it is taken in every state (flightcore.nav.commander).
        Without it, PX4's navigator still flies the target of an armed vehicle already in Hold (navigator_main.cpp:
        `param2 & 1 || nav_state == AUTO_LOITER`) while its commander answers UNSUPPORTED: so do we, and say so."""
        flags = p.p2
        if not (math.isfinite(flags) and 0.0 <= flags < 2.0**32) or int(flags) != CHANGE_MODE:
            status = self.commander.status
            if not (status.armed and status.mode is Mode.AUTO_LOITER):
                return UNSUPPORTED, (f"reposition refused: param2 {flags:g} is not "
                                     "MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (1): a reposition switches to Hold")
            result, reason = self._reposition(p)
            if result != ACCEPTED:  # not flown: why was said (here, or by the commander)
                return UNSUPPORTED, reason
            return UNSUPPORTED, (f"reposition flown in Hold; answered UNSUPPORTED as PX4 answers param2 "
                                 f"{flags:g} (not MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)")
        return self._reposition(p)

    def _reposition(self, p: CommandArgs) -> Result:
        """DO_REPOSITION's target checked and, if good, asked of the commander."""
        record = self.latest()
        if record is None:
            return DENIED, "reposition refused: no position estimate yet"
        here = record.measured
        limits = self.limits()
        xy, problem = self._target_xy(p, (here.x_m, here.y_m), limits)
        z = max(here.z_m, 0.0)  # on the ground the estimate may read a little below it
        if problem is None and not math.isnan(p.z):
            z = p.z - self.origin.alt_m
            problem = bounds.finite("altitude", p.z, "m") or bounds.altitude(z, limits)
        yaw = None
        if problem is None and not math.isnan(p.p4):
            yaw_ned, problem = bounds.heading(p.p4)  # said as the client sent it
            yaw = None if problem else wrap_pi(yaw_ned_to_nwu(yaw_ned))
        if problem is None and math.isinf(p.p1):  # a finite ≤ 0, or NaN, is the cruise speed
            problem = bounds.finite("speed", p.p1, "m/s")
        if problem is None:  # the uploaded fence, as PX4's navigator ("Reposition is outside geofence")
            problem = geofence.target_problem(self.commander.fence, xy, self.commander.settings.fence_action)
        if problem:
            return DENIED, f"reposition refused: {problem}"
        speed = p.p1 if math.isfinite(p.p1) and p.p1 > 0 else None
        return self._decided(Reposition((*xy, z), yaw, speed))

    def _target_xy(self, p: CommandArgs, here_xy: tuple, limits: bounds.Limits):
        """→ ((x, y) NWU to fly to, None) or (None, why not). PX4 moves only when both lat and lon are finite."""
        lat, lon = p.lat_lon()
        if math.isinf(lat) or math.isinf(lon):
            return None, bounds.lat_lon(lat, lon)
        if math.isnan(lat) or math.isnan(lon):
            return here_xy, None
        problem = bounds.lat_lon(lat, lon)
        if problem:
            return None, problem
        x, y, _ = ned_to_nwu(geodetic_to_ned(self.origin, lat, lon, self.origin.alt_m))
        return (x, y), bounds.horizontal((x, y), limits)

    def loiter_unlim(self, p: CommandArgs) -> Result:
        """NAV_LOITER_UNLIM as a command: hold at lat/lon/alt (each NaN: where the vehicle is), param4 the yaw in
        degrees (NaN: keep it) — flown as DO_REPOSITION with CHANGE_MODE flies it (AUTO.LOITER there), which is how
        PX4 flies the same item in a mission. PX4's commander answers the command itself UNSUPPORTED."""
        yaw_rad = math.radians(p.p4) if math.isfinite(p.p4) else p.p4
        result, reason = self.reposition(p._replace(p1=-1.0, p2=float(CHANGE_MODE), p4=yaw_rad))
        return result, reason.replace("reposition refused", "loiter refused", 1)

    def orbit(self, p: CommandArgs) -> Result:
        """DO_ORBIT as PX4's FlightTaskOrbit reads it (applyCommandParameters): param1 the radius, its sign the
        direction (> 0 clockwise), |r| within [1, MC_ORBIT_RAD_MAX]; param2 the speed (m/s; clipped to 10 m/s and
        to v^2/r < 2 m/s^2 as PX4 clips it); param3 ORBIT_YAW_BEHAVIOUR (5: unchanged); x/y/z the centre (lat,
        lon, altitude AMSL). NaN keeps the orbit's own (entering: 1 m, 1 m/s, MC_ORBIT_YAW_MOD, the centre where
        the vehicle is). Unlike PX4, which takes a bad radius and then flies its failsafe task, a radius of 0,
        an infinite one or one out of range is refused and the vehicle flies on what it flew."""
        record = self.latest()
        if record is None:
            return DENIED, "orbit refused: no position estimate yet"
        top = self.commander.settings.orbit_radius_max_m
        radius = velocity = yaw = xy = z = None
        if not math.isnan(p.p1):
            if not (math.isfinite(p.p1) and orbits.RADIUS_MIN_M <= abs(p.p1) <= top):
                return DENIED, (f"orbit refused: radius {p.p1:g} m is outside [{orbits.RADIUS_MIN_M:g}, {top:g}] "
                                "(MC_ORBIT_RAD_MAX; its sign is the direction)")
            radius = p.p1
        if not math.isnan(p.p2):
            if not math.isfinite(p.p2):
                return DENIED, f"orbit refused: {bounds.finite('velocity', p.p2, 'm/s')}"
            velocity = p.p2
        if not math.isnan(p.p3):
            if not (math.isfinite(p.p3) and p.p3 == round(p.p3) and 0 <= p.p3 <= orbits.UNCHANGED):
                return DENIED, f"orbit refused: yaw behaviour {p.p3:g} is not one of 0..5 (ORBIT_YAW_BEHAVIOUR)"
            yaw = None if int(p.p3) == orbits.UNCHANGED else int(p.p3)
        limits = self.limits()
        lat, lon = p.lat_lon()
        if not (math.isnan(lat) or math.isnan(lon)):
            xy, problem = self._target_xy(p, (record.measured.x_m, record.measured.y_m), limits)
            if problem:
                return DENIED, f"orbit refused: centre {problem}"
        if not math.isnan(p.z):
            z = p.z - self.origin.alt_m
            problem = bounds.finite("altitude", p.z, "m") or bounds.altitude(z, limits)
            if problem:
                return DENIED, f"orbit refused: {problem}"
        return self._decided(Orbit(radius, velocity, yaw, xy, z))

    def set_home(self, p: CommandArgs) -> Result:
        """DO_SET_HOME as PX4's commander takes it: param1 > 0.5 home here; else lat/lon/alt (AMSL), all three
        finite (else DENIED). A home on Earth within 10 km of the local origin and 500 m of its height (ours: the
        local frame is flat); HOME_POSITION goes out at once."""
        if math.isfinite(p.p1) and p.p1 > 0.5:
            return self._decided(SetHome(None))
        lat, lon = p.lat_lon()
        if not all(math.isfinite(v) for v in (lat, lon, p.z)):
            return DENIED, "set home refused: latitude, longitude and altitude must all be given (or param1 1: here)"
        problem = bounds.lat_lon(lat, lon)
        if problem:
            return DENIED, f"set home refused: {problem}"
        x, y, z = ned_to_nwu(geodetic_to_ned(self.origin, lat, lon, p.z))
        if math.hypot(x, y) > bounds.MAX_DISTANCE_M or abs(z) > bounds.MAX_ALTITUDE_M:
            return DENIED, (f"set home refused: {math.hypot(x, y):.0f} m from the local origin and {z:.0f} m above "
                            f"it, beyond {bounds.MAX_DISTANCE_M:g} m / {bounds.MAX_ALTITUDE_M:g} m")
        return self._decided(SetHome((x, y, z)))

    def change_speed(self, p: CommandArgs) -> Result:
        """param2 the speed (m/s), for this flight's mode: no parameter changes. As PX4's navigator reads it, any
        param2 ≤ 0 (the spec's −1 "no change" and −2 "default" among them) is back to MPC_XY_CRUISE."""
        speed = p.p2
        return self._decided(ChangeSpeed(None if math.isfinite(speed) and speed <= 0.0 else speed))

    def mission_start(self, p: CommandArgs) -> Result:
        # param1, the first item, as PX4 reads it: a given one (≥ 0) is where the mission starts;
        # resuming a paused mission is a mode change (DO_SET_MODE AUTO.MISSION), as MAVSDK does it.
        first = int(p.p1) if math.isfinite(p.p1) and p.p1 >= 0 else None
        if first is not None and not self.commander.set_mission_current(first):
            return DENIED, f"mission start: no item {first}"
        return self._decided(SetMode(Mode.AUTO_MISSION))

    def set_mission_current(self, p: CommandArgs) -> Result:
        seq = int(p.p1) if math.isfinite(p.p1) else -1
        if not self.missions.set_current(seq):
            return DENIED, f"mission has no item {p.p1:g}"
        return ACCEPTED, ""

    def set_mode(self, p: CommandArgs) -> Result:
        mode = mode_from_px4(int(p.p2), int(p.p3)) if math.isfinite(p.p2) and math.isfinite(p.p3) else None
        if mode is None:
            return DENIED, f"mode {p.p2:g}/{p.p3:g} is not flown by this vehicle"
        return self._decided(SetMode(mode))

    def set_message_interval(self, p: CommandArgs) -> Result:
        # FAILED, not DENIED, for a message or rate it will not stream: PX4's mavlink_receiver answers so.
        problem = self.streams.set_interval(p.p1, p.p2)
        return (FAILED, problem) if problem else (ACCEPTED, "")

    def get_message_interval(self, p: CommandArgs) -> Result:
        """MESSAGE_INTERVAL on the asking link, then ACCEPTED, for any id: as PX4 (mavlink_receiver.cpp
        get_message_interval), 0 µs for a message that is off or not streamed at all."""
        msg_id = int(round(p.p1)) if math.isfinite(p.p1) and 0 <= p.p1 < 65536 else 0  # uint16 on the wire
        self.asking.send(self.streams.mav.message_interval_encode(msg_id, self.streams.interval_of(p.p1)))
        return ACCEPTED, ""

    def inject_failure(self, p: CommandArgs) -> Result:
        """param1 FAILURE_UNIT, param2 FAILURE_TYPE, param3 the instance (0 all; PX4 counts from 1), each rounded as
        PX4 rounds them (+0.5). DENIED while SYS_FAILURE_EN is 0; a unit or type this vehicle does not apply is
        UNSUPPORTED, as PX4's failure injection answers it (flightcore.nav.failures has the table); an instance it
        does not have is ACCEPTED and changes nothing, as PX4 does, and said so."""
        if int(self.commander.settings.failure_injection) != 1:
            return DENIED, "failure injection refused: it is disabled (SYS_FAILURE_EN 0)"
        if not all(math.isfinite(v) and -1 < v < 256 for v in (p.p1, p.p2, p.p3)):
            return DENIED, f"failure injection refused: unit {p.p1}, type {p.p2}, instance {p.p3} are not numbers"
        unit, kind, instance = (int(v + 0.5) for v in (p.p1, p.p2, p.p3))
        unit_name = failures.UNIT_NAMES.get(unit, f"unit {unit}")
        type_name = failures.TYPE_NAMES.get(kind, f"type {kind}")
        if kind not in failures.SUPPORTED.get(unit, ()):
            return UNSUPPORTED, f"failure injection refused: {unit_name} {type_name} is not supported"
        count = failures.MOTORS if unit == failures.MOTOR else 1
        if instance > count:
            self._announce(f"failure injection: no {unit_name} {instance} (the vehicle has {count}): nothing "
                           f"changed", Severity.WARNING)
            return ACCEPTED, ""
        text = self.commander.failures.inject(unit, kind, instance)
        self._announce(text, Severity.INFO if kind == failures.OK else Severity.WARNING)
        return ACCEPTED, ""

    def _announce(self, text: str, severity: Severity) -> None:
        """Said as the commander's event: after the ACK, and in the core's log with the failsafes it leads to."""
        self.commander.on_event(Event(text, severity))

    def request_message(self, p: CommandArgs) -> Result:
        msg_id = int(p.p1) if math.isfinite(p.p1) else None
        if msg_id in IDENTITY_MESSAGES:  # identity.py: answered on the asking link, as PX4's streams answer them
            return self._answer(IDENTITY_MESSAGES[msg_id](self, p))
        return self._sent(NAMES_BY_ID.get(msg_id), p)

    def _answer(self, messages: list) -> Result:
        """PROTOCOL_VERSION, AVAILABLE_MODES, CURRENT_MODE on the asking link; none to send is DENIED (PX4's
        request_message returns false: an AVAILABLE_MODES index past the last mode)."""
        if not messages:
            return DENIED, "requested message not available (no such mode index)"
        for msg in messages:
            self.asking.send(msg)
        return ACCEPTED, ""

    def _sent(self, name: str | None, p: CommandArgs) -> Result:
        if not (name and self.broadcast(name)):
            return DENIED, f"message {p.p1:g} is not available"
        return ACCEPTED, ""
