"""PX4 SITL's environment variables, read as PX4's launch scripts and simulators read them, for `flightstack up`,
`sitl` and `core` (README.md, "PX4's environment variables"). Stdlib and flightmath only; pure: the environment is
passed in.

- `PX4_SIM_SPEED_FACTOR` → `--speed` of `sitl` and `up`. PX4: the simulator's speed (px4-rc.simulator sets
  Gazebo's real_time_factor; Gazebo Classic's mavlink plugin takes a finite number > 0 and aborts on anything
  else); rcS also stretches COM_*_LOSS_T by it.
- `PX4_HOME_LAT`, `PX4_HOME_LON`, `PX4_HOME_ALT` → `--home` of `sitl`, `core` and `up`. PX4: the simulator's home,
  degrees and metres AMSL, each read alone (px4-rc.simulator: SIH_LOC_LAT0/LON0/H0 if set; Gazebo Classic's GPS
  plugin: `std::stod`); an unset one keeps the world's, here PX4's default home's.
- `PX4_INSTANCE` → `--instance` of `sitl`, `core` and `up`. PX4 takes `px4 -i N` (its rcS sees `px4_instance`).

A flag given on the command line wins over the variable; an empty variable counts as unset (rcS tests `-n`).
Where we are stricter than PX4: a value that is not wholly a number (`std::stod` would take `47.3abc` as 47.3), a
latitude or longitude out of range, a speed ≤ 0 or not finite, an instance out of 0 … MAX_INSTANCE: each is refused
with the variable named, before anything starts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from flightproto.ports import MAX_INSTANCE

SPEED_ENV = "PX4_SIM_SPEED_FACTOR"
HOME_ENV = ("PX4_HOME_LAT", "PX4_HOME_LON", "PX4_HOME_ALT")
INSTANCE_ENV = "PX4_INSTANCE"
DEFAULT_SPEED = 1.0
DEFAULT_INSTANCE = 0


def _value(environ: Mapping[str, str], name: str) -> str | None:
    text = environ.get(name)
    return text.strip() if text is not None and text.strip() else None


def _number(environ: Mapping[str, str], name: str, what: str) -> float | None:
    text = _value(environ, name)
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"environment variable {name}={environ[name]!r} is not a number ({what})") from None
    return value


def env_speed(environ: Mapping[str, str]) -> float | None:
    """PX4_SIM_SPEED_FACTOR as --speed (None: unset). Like PX4's simulator, only a finite factor > 0."""
    speed = _number(environ, SPEED_ENV, "the simulator's speed factor, > 0")
    if speed is not None and not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"environment variable {SPEED_ENV}={environ[SPEED_ENV]!r} must be a finite speed factor "
                         f"> 0 (1 = real time; --speed 0 runs as fast as possible)")
    return speed


def env_home(environ: Mapping[str, str]) -> str | None:
    """PX4_HOME_LAT/LON/ALT as --home's LAT,LON,ALT (None: none of them set); an unset one keeps PX4's default
    home's value, as PX4's simulator keeps its world's."""
    from flightmath.geo import DEFAULT_HOME

    lat_name, lon_name, alt_name = HOME_ENV
    lat = _number(environ, lat_name, "latitude in degrees")
    lon = _number(environ, lon_name, "longitude in degrees")
    alt = _number(environ, alt_name, "altitude in metres above mean sea level")
    if lat is None and lon is None and alt is None:
        return None
    if lat is not None and not -90.0 < lat < 90.0:
        raise ValueError(f"environment variable {lat_name}={environ[lat_name]!r} must be a latitude in (−90, 90) °")
    if lon is not None and not -180.0 <= lon <= 180.0:
        raise ValueError(f"environment variable {lon_name}={environ[lon_name]!r} must be a longitude in "
                         f"[−180, 180] °")
    if alt is not None and not math.isfinite(alt):
        raise ValueError(f"environment variable {alt_name}={environ[alt_name]!r} must be a finite altitude in m")
    lat = DEFAULT_HOME.lat_deg if lat is None else lat
    lon = DEFAULT_HOME.lon_deg if lon is None else lon
    alt = DEFAULT_HOME.alt_m if alt is None else alt
    return f"{lat!r},{lon!r},{alt!r}"


def env_instance(environ: Mapping[str, str]) -> int | None:
    """PX4_INSTANCE as --instance (None: unset): a whole number in 0 … MAX_INSTANCE."""
    text = _value(environ, INSTANCE_ENV)
    if text is None:
        return None
    try:
        instance = int(text)
    except ValueError:
        raise ValueError(f"environment variable {INSTANCE_ENV}={environ[INSTANCE_ENV]!r} is not a whole number "
                         f"(the vehicle instance, 0 … {MAX_INSTANCE})") from None
    if not 0 <= instance <= MAX_INSTANCE:
        raise ValueError(f"environment variable {INSTANCE_ENV}={environ[INSTANCE_ENV]!r} must be in "
                         f"0 … {MAX_INSTANCE}")
    return instance


def apply_px4_env(args, environ: Mapping[str, str], speed: bool = False, home: bool = False,
                  instance: bool = False) -> str | None:
    """Fill the flags the command line left unset (None) from PX4's variables, then from the defaults; a flag
    given wins, and its variable is then not even read. Returns why a variable is unusable (None if none is).
    `speed`, `home`, `instance`: which of --speed, --home, --instance this command has."""
    try:
        if speed and args.speed is None:
            value = env_speed(environ)
            args.speed = DEFAULT_SPEED if value is None else value
        if home and args.home is None:
            args.home = env_home(environ)  # None: PX4's default home (flightproto.process.parse_home)
        if instance and args.instance is None:
            value = env_instance(environ)
            args.instance = DEFAULT_INSTANCE if value is None else value
    except ValueError as e:
        return str(e)
    return None
