"""The MAVLink shell: SERIAL_CONTROL with device SERIAL_CONTROL_DEV_SHELL, a small shell of PX4 SITL's shape.

As PX4 serves it (src/modules/mavlink/mavlink_receiver.cpp handle_message_serial_control, mavlink_shell.cpp, and on
SITL platforms/posix/.../px4_daemon/pxh.cpp run_remote_pxh): one shell per link, opened by the first SERIAL_CONTROL
for the shell device; a message with the REPLY flag is ignored; its `count` bytes (of the 70) are written to the
shell; a message without RESPOND ends the session (its bytes are still run; what the shell says then is dropped:
the client stopped listening). TIMEOUT, EXCLUSIVE, BLOCKING and MULTI are ignored, as PX4 ignores them. The shell
echoes every character above 3 it is given (the smaller ones are dropped), runs the line at '\\n', then prints the
prompt "pxh> "; lines end with '\\n' (POSIX: no '\\r'). Its output goes back as SERIAL_CONTROL with the REPLY flag,
70 bytes at most a message, a few messages a service of the face (PX4: one per pass
of its link's loop), from a bounded buffer.

A line is at most LINE_MAX characters: PX4 SITL's pxh keeps any length (a std::string), NuttX's nsh cuts at
CONFIG_NSH_LINELEN; here the characters past the limit are not echoed or kept and the line is refused when it ends
("line too long"), so a 10 000-character line costs neither memory nor a 10 kB echo, and runs nothing.

The commands run through the same paths as their MAVLink messages (the `ShellContext`'s callables, given by the
face): `commander ...` and `failure ...` as COMMAND_LONGs through the command table (flightcore.io.mavlink.commands:
MAV_CMD_COMPONENT_ARM_DISARM, NAV_TAKEOFF, NAV_LAND, DO_SET_MODE, INJECT_FAILURE), `param set` as a PARAM_SET.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as M

from flightproto.modes import PX4_MODES, PX4_NAMES, Mode

PROMPT = b"pxh> "
DATA_LEN = 70  # SERIAL_CONTROL.data
LINE_MAX = 120  # characters a line may have (PX4's boards: CONFIG_LINE_MAX=120)
OUT_MAX = 16384  # bytes of output a session holds before the rest is cut (said)
SENDS_PER_SERVICE = 4  # SERIAL_CONTROL replies a session sends per service of the face (250 Hz: ≈ 70 kB/s)
SHELL = M.SERIAL_CONTROL_DEV_SHELL
ACCEPTED = M.MAV_RESULT_ACCEPTED
RESULT_NAMES = {v: k.removeprefix("MAV_RESULT_") for k, v in vars(M).items()
                if k.startswith("MAV_RESULT_") and not k.endswith("ENUM_END")}
# PX4's `failure` words (src/systemcmds/failure/failure.cpp): the FAILURE_UNIT / FAILURE_TYPE enums of common.xml.
FAILURE_UNITS = {k.split("_", 3)[3].lower(): v for k, v in vars(M).items()
                 if k.startswith(("FAILURE_UNIT_SENSOR_", "FAILURE_UNIT_SYSTEM_"))}
FAILURE_TYPES = {k.removeprefix("FAILURE_TYPE_").lower(): v for k, v in vars(M).items()
                 if k.startswith("FAILURE_TYPE_") and not k.endswith("ENUM_END")}
# `commander mode` words, as PX4's commander takes them (Commander.cpp custom_command), for the modes flown here.
MODE_WORDS = {"posctl": Mode.POSCTL, "altctl": Mode.ALTCTL, "stabilized": Mode.STABILIZED, "offboard": Mode.OFFBOARD,
              "orbit": Mode.ORBIT, "auto:mission": Mode.AUTO_MISSION, "auto:loiter": Mode.AUTO_LOITER,
              "auto:rtl": Mode.AUTO_RTL, "auto:takeoff": Mode.AUTO_TAKEOFF, "auto:land": Mode.AUTO_LAND,
              "auto:follow_target": Mode.AUTO_FOLLOW_TARGET}
HELP = """Builtin Commands:
  commander   arm [-f] | disarm [-f] | takeoff | land | mode <mode> | status
  failure     <unit> <type> [-i <instance>]   (units: {units}; types: {types})
  help        this list
  listener    <topic>   (topics: {topics})
  param       show [pattern] | set <name> <value>
  status      the vehicle's state
"""


@dataclass
class ShellContext:
    """What the shell may reach, given by the face: each runs the path its MAVLink message takes."""

    params: object  # flightcore.params.store.ParamStore
    set_param: Callable  # (name, value, signed) -> (accepted, text): PARAM_SET's path
    command: Callable  # (MAV_CMD, p1..p7) -> (MAV_RESULT, reason, [texts the commander said]): COMMAND_LONG's path
    record: Callable  # () -> the last tick's record (flightcore.tick.TickRecord) or None
    commander: object  # flightcore.nav.commander.Commander: status, failsafes, battery


class Session:
    """One link's shell: the line being typed and the output waiting to go."""

    def __init__(self):
        self.line = bytearray()
        self.dropped = 0  # characters past LINE_MAX in this line
        self.out = bytearray()
        self.cut = False  # output was cut at OUT_MAX (said once, at the end of it)
        self.signed = False  # the last SERIAL_CONTROL was signed (PARAM_SET's signing rule)

    def say(self, text: str | bytes) -> None:
        data = text.encode() if isinstance(text, str) else text
        room = OUT_MAX - len(self.out)
        if len(data) > room:
            data, self.cut = data[:max(room, 0)], True
        self.out += data


class Shell:
    def __init__(self, ctx: ShellContext):
        self.ctx = ctx
        self.sessions: dict[object, Session] = {}  # link → its session
        self.lines_refused = 0  # lines over LINE_MAX
        self.commands = {"help": self._help, "param": self._param, "commander": self._commander,
                         "failure": self._failure, "status": self._status, "listener": self._listener}

    # --- the link side ---------------------------------------------------------------------------

    def handle(self, link, msg) -> None:
        """The router's handler for SERIAL_CONTROL."""
        if msg.device != SHELL or msg.flags & M.SERIAL_CONTROL_FLAG_REPLY:
            return  # PX4 serves only the shell, and never a reply
        s = self.sessions.get(link)
        if s is None:
            s = self.sessions[link] = Session()
        s.signed = bool(msg.get_signed())
        data = bytes(msg.data[:min(max(msg.count, 0), DATA_LEN)])
        self._feed(s, data)
        if not msg.flags & M.SERIAL_CONTROL_FLAG_RESPOND and not s.line:  # PX4: no response asked, the shell is
            del self.sessions[link]  # no longer used. A piece of a longer line (MAVSDK sends all but the last so)
            # waits for the rest, and what the session has to say stays: the answer of the line before it is not
            # yet sent when a client sends its lines back to back

    def service(self) -> None:
        """Between ticks: the next few pieces of every session's output."""
        if not self.sessions:
            return
        for link, s in self.sessions.items():
            for _ in range(SENDS_PER_SERVICE):
                if not s.out:
                    break
                piece, s.out = bytes(s.out[:DATA_LEN]), s.out[DATA_LEN:]
                # (newer PX4 addresses it to the writer, SERIAL_CONTROL's target extension fields; the installed
                # common.xml has none: it goes to the link's peers, as every answer does)
                link.send(link.mav.serial_control_encode(SHELL, M.SERIAL_CONTROL_FLAG_REPLY, 0, 0, len(piece),
                                                         list(piece.ljust(DATA_LEN, b"\0"))))

    # --- the shell -------------------------------------------------------------------------------

    def _feed(self, s: Session, data: bytes) -> None:
        echo = bytearray()
        for c in data:
            if c == 0x0A:
                s.say(bytes(echo) + b"\n")
                echo.clear()
                self._line(s)
                s.say(PROMPT)
            elif c > 3:
                if len(s.line) < LINE_MAX:
                    s.line.append(c)
                    echo.append(c)
                else:
                    s.dropped += 1
        if echo:
            s.say(bytes(echo))

    def _line(self, s: Session) -> None:
        line, dropped = bytes(s.line), s.dropped
        s.line, s.dropped = bytearray(), 0
        if dropped:
            self.lines_refused += 1
            s.say(f"line too long: {len(line) + dropped} characters, at most {LINE_MAX}; nothing run\n")
        else:
            words = line.decode("utf-8", "replace").split()
            if words and not words[0].startswith("#"):
                run = self.commands.get(words[0])
                if run is None:
                    s.say(f"Invalid command: {words[0]}\ntype 'help' for a list of commands\n")
                elif run(s, words[1:]):
                    s.say(f"Command '{words[0]}' failed, returned 1.\n")
        if s.cut:
            s.out = s.out[:OUT_MAX - 40] + b"\n[output cut at 16 KiB]\n"
            s.cut = False

    def _help(self, s: Session, args) -> int:
        s.say(HELP.format(units=", ".join(FAILURE_UNITS), types=", ".join(FAILURE_TYPES), topics=", ".join(TOPICS)))
        return 0

    def _param(self, s: Session, args) -> int:
        store = self.ctx.params
        if args[:1] == ["show"] and len(args) <= 2:
            pattern = args[1] if len(args) == 2 else "*"
            shown = 0
            s.say("Symbols: x = used, + = saved, * = unsaved\n")
            for i, d in enumerate(store.defs):
                if fnmatch.fnmatchcase(d.name, pattern):
                    value = store.get(d.name)
                    saved = "+" if value != d.default else " "
                    s.say(f"x {saved} {d.name} [{i},{len(store)}] : {_value(value, d)}\n")
                    shown += 1
            s.say(f"\n {shown}/{len(store)} parameters shown.\n")
            return 0
        if args[:1] == ["set"] and len(args) == 3:
            name, text = args[1], args[2]
            d = store.by_name.get(name)
            if d is None:
                s.say(f"Parameter {name} not found.\n")
                return 1
            try:
                value = float(text)
            except ValueError:
                s.say(f"{name}: {text!r} is not a number\n")
                return 1
            old = store.get(name)
            accepted, reason = self.ctx.set_param(name, value, s.signed)
            if not accepted:
                s.say(f"{reason}\n")
                return 1
            s.say(f"  {name}: curr: {_value(old, d)} -> new: {_value(store.get(name), d)}\n")
            if reason:
                s.say(f"  {reason}\n")
            return 0
        s.say("usage: param show [pattern] | param set <name> <value>\n")
        return 1

    def _commander(self, s: Session, args) -> int:
        word = args[0] if args else ""
        force = "-f" in args[1:]
        if word in ("arm", "disarm") and len(args) <= 2:
            return self._run(s, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if word == "arm" else 0.0,
                             21196.0 if force else 0.0)
        if word == "takeoff" and len(args) == 1:  # PX4's commander: to MIS_TAKEOFF_ALT (NaN altitude)
            return self._run(s, M.MAV_CMD_NAV_TAKEOFF, *(math.nan,) * 7)
        if word == "land" and len(args) == 1:
            return self._run(s, M.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan)
        if word == "mode" and len(args) == 2:
            mode = MODE_WORDS.get(args[1].lower())
            if mode is None:
                s.say(f"argument {args[1]} unsupported; modes: {', '.join(MODE_WORDS)}\n")
                return 1
            main, sub = PX4_MODES[mode]
            return self._run(s, M.MAV_CMD_DO_SET_MODE, float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main),
                             float(sub))
        if word == "status" and len(args) == 1:
            return self._status(s, [])
        s.say("usage: commander arm [-f] | disarm [-f] | takeoff | land | mode <mode> | status\n")
        return 1

    def _failure(self, s: Session, args) -> int:
        """PX4's `failure <unit> <type> [-i <instance>]`: MAV_CMD_INJECT_FAILURE through the command table."""
        instance = 0.0
        if len(args) == 4 and args[2] == "-i" and args[3].isdigit():
            instance, args = float(args[3]), args[:2]
        if len(args) != 2:
            s.say("usage: failure <unit> <type> [-i <instance>]\n")
            return 1
        unit, kind = FAILURE_UNITS.get(args[0].lower()), FAILURE_TYPES.get(args[1].lower())
        if unit is None or kind is None:
            s.say(f"unknown failure {'unit' if unit is None else 'type'} "
                  f"{args[0] if unit is None else args[1]}; units: {', '.join(FAILURE_UNITS)}; "
                  f"types: {', '.join(FAILURE_TYPES)}\n")
            return 1
        return self._run(s, M.MAV_CMD_INJECT_FAILURE, float(unit), float(kind), instance)

    def _run(self, s: Session, cmd: int, *params: float) -> int:
        result, reason, texts = self.ctx.command(cmd, *params)
        for text in texts:
            s.say(f"{text}\n")
        if result != ACCEPTED:
            if reason:
                s.say(f"{reason}\n")
            s.say(f"command {cmd} {RESULT_NAMES.get(result, result)}\n")
            return 1
        return 0

    def _status(self, s: Session, args) -> int:
        c, record = self.ctx.commander, self.ctx.record()
        st = c.status
        s.say(f"armed: {'yes' if st.armed else 'no'}\nmode: {PX4_NAMES[st.mode]}\n"
              f"landed: {'yes' if st.landed else 'no'}\n")
        if record is not None:
            m = record.measured
            s.say(f"t: {record.t_us / 1e6:.3f} s\nposition NWU: {m.x_m:.2f} {m.y_m:.2f} {m.z_m:.2f} m\n")
        s.say(f"battery: {c.battery.percent} %\nfailsafes: {', '.join(c.failsafes) or 'none'}\n")
        failures = getattr(c, "failures", None)  # flightcore.nav.failures, what INJECT_FAILURE injected
        if failures is not None:
            s.say(f"failures injected: {failures.describe()}\n")
        return 0

    def _listener(self, s: Session, args) -> int:
        if len(args) != 1:
            s.say(f"usage: listener <topic>; topics: {', '.join(TOPICS)}\n")
            return 1
        pick = TOPICS.get(args[0])
        if pick is None:
            s.say(f"Topic {args[0]} did not match any known topics; topics: {', '.join(TOPICS)}\n")
            return 1
        record = self.ctx.record()
        if record is None:
            s.say(f"never published ({args[0]}: no tick yet)\n")
            return 0
        s.say(f"\nTOPIC: {args[0]}\n")
        for name, value in pick(record):
            s.say(f"    {name}: {_field(value)}\n")
        return 0


def _value(value, d) -> str:
    return str(int(value)) if d.type == 6 else f"{value:.4f}"  # MAV_PARAM_TYPE_INT32, as PX4 prints them


def _field(value) -> str:
    if isinstance(value, float):
        return f"{value:.6f}"
    if isinstance(value, tuple) and not hasattr(value, "_fields"):
        return "[" + ", ".join(_field(v) for v in value) + "]"
    if isinstance(value, Mode):
        return PX4_NAMES[value]
    return str(value)


def _fields(obj, prefix: str = ""):
    """(name, value) of a record's fields, nested records flattened (measured.x_m)."""
    names = getattr(obj, "_fields", None) or getattr(obj, "__slots__", None) or getattr(
        obj, "__dataclass_fields__", None)
    if not names:
        yield prefix.rstrip("."), obj
        return
    for name in names:
        value = getattr(obj, name)
        if hasattr(value, "_fields") or hasattr(value, "__dataclass_fields__"):
            yield from _fields(value, f"{prefix}{name}.")
        else:
            yield f"{prefix}{name}", value


# The topics `listener` knows: the tick's record whole, and the parts of it that PX4's topics of the same name hold.
TOPICS: dict[str, Callable] = {
    "tick": lambda r: _fields(r),
    "vehicle_local_position": lambda r: _fields(r.measured),
    "vehicle_status": lambda r: (("timestamp_us", r.t_us), ("armed", r.armed), ("mode", r.mode)),
    "actuator_motors": lambda r: (("timestamp_us", r.t_us), ("control", r.commands),
                                  ("rotor_speeds_radps", r.rotor_speeds_radps), ("saturated", r.saturated)),
}
