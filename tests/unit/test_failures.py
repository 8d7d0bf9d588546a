"""flightcore.nav.failures on what the streams relay: the simulator's HIL_SENSOR (a real pymavlink message, as
flightcore.io.simlink decodes it) as the core loop hands it to the IMU and baro streams with a sensor failed."""

from types import SimpleNamespace

from pymavlink.dialects.v20 import common as M

from flightcore.io.loop import CoreLoop
from flightcore.nav import failures as F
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
