"""flightcore.nav.failures on what the streams relay: the simulator's HIL_SENSOR (a real pymavlink message, as
flightcore.io.simlink decodes it) as the core loop hands it to the IMU and baro streams with a sensor failed."""

from types import SimpleNamespace

from pymavlink.dialects.v20 import common as M

from flightcore.io.loop import CoreLoop
from flightcore.nav import failures as F
from flightmath.state import MeasuredState
from flightproto.simlink import new_mavlink


def hil_sensor(t_us: int, k: float):
    mav = new_mavlink(1, 1)
    frame = mav.hil_sensor_encode(t_us, k, k, -9.8 + k, 0.1 * k, 0.2 * k, 0.3 * k, 0.2, 0.0, 0.4, 960.0 + k,
                                  0.0, 400.0 + k, 20.0, 0x1FFF).pack(mav)
    return new_mavlink(2, 1).decode(bytearray(frame))


def test_no_failure_is_the_same_message():
    f = F.Failures()
    msg = hil_sensor(1000, 0.5)
    assert f.sensor(msg) is msg and f.sensor(None) is None


def test_the_loop_relays_a_failed_sensor_as_it_was_when_it_failed_and_the_others_as_they_are():
    samples = iter([hil_sensor(1000 * i, 0.1 * i) for i in range(1, 6)])
    link = SimpleNamespace(sensor=None)
    face = SimpleNamespace(streams=SimpleNamespace(sensor=None))
    core = SimpleNamespace(failures=F.Failures())
    CoreLoop(core, link, face=face, status_period_s=None)
    link.sensor = next(samples)
    assert face.streams.sensor() is link.sensor
    core.failures.inject(F.BARO, F.OFF, 0)
    core.failures.inject(F.MAG, F.STUCK, 0)
    first = face.streams.sensor()  # the sample they failed on
    link.sensor = next(samples)
    later = face.streams.sensor()
    assert (later.abs_pressure, later.pressure_alt, later.xmag) == (first.abs_pressure, first.pressure_alt,
                                                                    first.xmag)
    assert later.xacc == link.sensor.xacc != first.xacc  # the accelerometer still reports
    assert link.sensor.abs_pressure != later.abs_pressure  # the simulator's own sample is left as it was
    assert later.get_type() == "HIL_SENSOR" and isinstance(later, M.MAVLink_hil_sensor_message)
    core.failures.inject(F.BARO, F.OK, 0)
    core.failures.inject(F.MAG, F.OK, 0)
    link.sensor = next(samples)
    assert face.streams.sensor() is link.sensor and not core.failures.active


def test_gps_stuck_and_wrong_are_lost_as_off_is_after_the_dead_reckoning_and_ok_gives_the_position_back():
    """A repeated old fix and one 1° away give the estimate nothing it can use: as off, the estimate follows the
    simulator's state for DEAD_RECKONING_S (inertial dead reckoning), then holds its horizontal position."""
    for kind in (F.OFF, F.STUCK, F.WRONG):
        f = F.Failures()
        moving = [MeasuredState(0.1 * k, 0.2 * k, 2.0 - 0.01 * k, 1.0, 2.0, 0.0, 0, 0, 0, 0, 0, 0) for k in range(200)]
        f.inject(F.GPS, kind, 0)
        seen, lost = [], []
        for k, m in enumerate(moving):  # 10 s, every 50 ms
            seen.append(f.sensed(10.0 + 0.05 * k, m))
            lost.append(f.position_lost)
        first_lost = lost.index(True)
        assert abs(0.05 * first_lost - F.DEAD_RECKONING_S) < 0.06 and all(lost[first_lost:])
        assert seen[:first_lost] == moving[:first_lost]  # dead reckoning: the state as the simulator sent it
        last = moving[first_lost - 1]
        assert {(m.x_m, m.y_m, m.vx_nwu_mps, m.vy_nwu_mps) for m in seen[first_lost:]} == {
            (last.x_m, last.y_m, last.vx_nwu_mps, last.vy_nwu_mps)}  # then held
        assert [m.z_m for m in seen] == [m.z_m for m in moving]  # the height is not the GPS's
        f.inject(F.GPS, F.OK, 0)
        assert not f.position_lost and not f.active


def test_a_restarted_clock_starts_the_dead_reckoning_again():
    f = F.Failures()
    m = MeasuredState(1.0, 2.0, 3.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    f.inject(F.GPS, F.OFF, 0)
    f.sensed(100.0, m)
    f.sensed(0.0, m)  # a new simulator: time from 0
    f.sensed(F.DEAD_RECKONING_S - 0.1, m)
    assert not f.position_lost
    f.sensed(F.DEAD_RECKONING_S, m)
    assert f.position_lost


def test_a_new_type_of_a_failed_gps_keeps_the_position_lost_and_motors_ok_one_by_one():
    f = F.Failures()
    m = MeasuredState(1.0, 2.0, 3.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    f.inject(F.GPS, F.STUCK, 0)
    f.sensed(0.0, m)
    f.sensed(F.DEAD_RECKONING_S, m)
    assert f.position_lost
    f.inject(F.GPS, F.OFF, 0)  # still no GPS: still lost, the same position held
    moved = m._replace(x_m=50.0)
    assert f.sensed(F.DEAD_RECKONING_S + 0.02, moved).x_m == 1.0 and f.position_lost
    assert f.inject(F.MOTOR, F.OFF, 0) == "CMD_INJECT_FAILURE, motors off" and f.motors_off == {0, 1, 2, 3}
    assert f.inject(F.MOTOR, F.OK, 3) == "CMD_INJECT_FAILURE, motor 3 ok"
    assert f.rotor_commands((0.5, 0.5, 0.5, 0.5)) == (0.0, 0.0, 0.5, 0.0)
    assert f.describe() == "GPS off, motor 1 off, motor 2 off, motor 4 off"
