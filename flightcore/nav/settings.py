"""The parameters the commander flies by, as one record: what its modes fly, and its failsafes' thresholds and
actions. Each field names the PX4 parameter it comes from (declared in flightcore.params.store); the core applies
a changed parameter at a tick boundary by building a new record (`FlightSettings.from_params`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields


def _param(name: str, default: float):
    return field(default=default, metadata={"param": name})


@dataclass
class FlightSettings:
    takeoff_alt_m: float = _param("MIS_TAKEOFF_ALT", 2.5)
    climb_speed_mps: float = 1.5  # no parameter
    land_speed_mps: float = _param("MPC_LAND_SPEED", 0.7)
    cruise_speed_mps: float = _param("MPC_XY_CRUISE", 5.0)
    rtl_alt_m: float = _param("RTL_RETURN_ALT", 30.0)
    rtl_min_dist_m: float = _param("RTL_MIN_DIST", 10.0)  # nearer home, no climb first
    rtl_type: int = _param("RTL_TYPE", 0)  # where a return goes: home or a rally point (flightcore.nav.rally)
    disarm_after_land_s: float = _param("COM_DISARM_LAND", 2.0)  # < 0: never
    acceptance_radius_m: float = _param("NAV_ACC_RAD", 2.0)
    altitude_radius_m: float = _param("NAV_MC_ALT_RAD", 0.8)
    # Failsafes (flightcore.nav.failsafes): thresholds, and the parameters that pick an action.
    data_link_loss_s: float = _param("COM_DL_LOSS_T", 10.0)
    data_link_action: int = _param("NAV_DLL_ACT", 0)
    offboard_loss_s: float = _param("COM_OF_LOSS_T", 1.0)
    offboard_loss_action: int = _param("COM_OBL_RC_ACT", 0)
    fence_action: int = _param("GF_ACTION", 2)  # PX4's: 0 none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land
    fence_predict: int = _param("GF_PREDICT", 0)  # 1: test the fence where the vehicle would stop
    fence_radius_m: float = _param("GF_MAX_HOR_DIST", 0.0)  # 0: no limit
    fence_height_m: float = _param("GF_MAX_VER_DIST", 0.0)  # 0: no limit
    battery_low: float = _param("BAT_LOW_THR", 0.15)  # share of the charge
    battery_critical: float = _param("BAT_CRIT_THR", 0.07)
    battery_drain_s: float = _param("SIM_BAT_DRAIN", 600.0)  # the simulated battery, drained at hover
    failure_injection: int = _param("SYS_FAILURE_EN", 0)  # 1: MAV_CMD_INJECT_FAILURE accepted (nav.failures)
    posctl_nav_loss: int = _param("COM_POSCTL_NAVL", 0)  # position lost in POSCTL: 0 ALTCTL, 1 land
    # Orbit (flightcore.nav.orbit): PX4's FlightTaskOrbit parameters.
    orbit_radius_max_m: float = _param("MC_ORBIT_RAD_MAX", 1000.0)
    orbit_yaw_mode: int = _param("MC_ORBIT_YAW_MOD", 0)  # ORBIT_YAW_BEHAVIOUR when the command leaves it
    # Manual control (flightcore.nav.sticks) and its loss (the "manual control lost" failsafe row).
    rc_loss_s: float = _param("COM_RC_LOSS_T", 0.5)
    rc_loss_action: int = _param("NAV_RCL_ACT", 2)  # 1 hold, 2 return, 3 land
    rc_loss_except: int = _param("COM_RCL_EXCEPT", 0)  # bits: 0 mission, 1 auto modes, 2 offboard
    rc_in_mode: int = _param("COM_RC_IN_MODE", 3)  # 4: stick input ignored
    vel_manual_mps: float = _param("MPC_VEL_MANUAL", 10.0)
    acc_hor_mps2: float = _param("MPC_ACC_HOR", 3.0)
    jerk_max_mps3: float = _param("MPC_JERK_MAX", 8.0)
    jerk_auto_mps3: float = _param("MPC_JERK_AUTO", 4.0)  # missions (flightcore.nav.mission_path), braking
    xy_traj_p: float = _param("MPC_XY_TRAJ_P", 0.5)  # a corner's share of MPC_ACC_HOR
    tilt_max_air_deg: float = _param("MPC_TILTMAX_AIR", 45.0)
    man_tilt_max_deg: float = _param("MPC_MAN_TILT_MAX", 35.0)
    hold_dz: float = _param("MPC_HOLD_DZ", 0.1)
    xy_man_expo: float = _param("MPC_XY_MAN_EXPO", 0.6)
    z_man_expo: float = _param("MPC_Z_MAN_EXPO", 0.6)
    yaw_expo: float = _param("MPC_YAW_EXPO", 0.6)
    z_vel_up_mps: float = _param("MPC_Z_VEL_MAX_UP", 3.0)
    z_vel_down_mps: float = _param("MPC_Z_VEL_MAX_DN", 1.5)
    acc_up_mps2: float = _param("MPC_ACC_UP_MAX", 4.0)
    acc_down_mps2: float = _param("MPC_ACC_DOWN_MAX", 3.0)
    man_yaw_max_dps: float = _param("MPC_MAN_Y_MAX", 150.0)
    man_yaw_tau_s: float = _param("MPC_MAN_Y_TAU", 0.08)
    # Follow-me (flightcore.nav.follow).
    follow_height_m: float = _param("FLW_TGT_HT", 8.0)
    follow_distance_m: float = _param("FLW_TGT_DST", 8.0)
    follow_angle_deg: float = _param("FLW_TGT_FA", 180.0)
    follow_responsiveness: float = _param("FLW_TGT_RS", 0.1)
    follow_altitude_mode: int = _param("FLW_TGT_ALT_M", 0)
    follow_max_vel_mps: float = _param("FLW_TGT_MAX_VEL", 5.0)

    @classmethod
    def from_params(cls, get: Callable[[str], float]) -> FlightSettings:
        """The settings a parameter store's values describe (`get` is ParamStore.get)."""
        return cls(**{f.name: get(f.metadata["param"]) for f in fields(cls) if "param" in f.metadata})

    def param(self, name: str) -> float:
        """The value of PX4 parameter `name` in these settings."""
        return getattr(self, PARAM_FIELDS[name])


PARAM_FIELDS: dict[str, str] = {f.metadata["param"]: f.name for f in fields(FlightSettings) if "param" in f.metadata}
