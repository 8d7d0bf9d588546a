"""MAVSDK-Python's own geofence and rally point calls against a real vehicle (`flightstack up`, as
tests/compat/test_compat_mavsdk.py starts it, and with its scenario script's helpers): `geofence.upload_geofence`
of a 50-vertex inclusion polygon and an exclusion circle (timed from the call to its return, which is MAVSDK
reading the vehicle's MISSION_ACK), `geofence.download_geofence`, a self-crossing polygon refused with the old
fence kept, `geofence.clear_geofence`, and `mission_raw.upload_rally_points` / `download_rallypoints`."""

import math
import time

from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle
from test_compat_mavsdk import run_scenario

SCENARIO = r'''
async def geofence(drone, instance):
    from mavsdk_grpc.geofence import Circle, FenceType, GeofenceData, GeofenceError, Point, Polygon
    from mavsdk_grpc.mission_raw import MissionItem as RawItem

    home = await first(drone.telemetry.home(), lambda h: True, 5, "home")
    at = lambda n, e: Point(*offset(home.latitude_deg, home.longitude_deg, n, e))
    ring = [at(40.0 * math.cos(2 * math.pi * k / 50), 40.0 * math.sin(2 * math.pi * k / 50)) for k in range(50)]
    good = GeofenceData([Polygon(ring, FenceType.INCLUSION)], [Circle(at(15.0, 15.0), 5.0, FenceType.EXCLUSION)])
    t0 = time.monotonic()
    await drone.geofence.upload_geofence(good)
    out("uploaded", seconds=time.monotonic() - t0)
    back = await drone.geofence.download_geofence()
    out("downloaded", polygons=len(back.polygons), vertices=len(back.polygons[0].points), circles=len(back.circles),
        radius=back.circles[0].radius)
    bowtie = GeofenceData([Polygon([at(10, -10), at(-10, 10), at(10, 10), at(-10, -10)], FenceType.INCLUSION)], [])
    try:
        await drone.geofence.upload_geofence(bowtie)
        out("bowtie", error=None)
    except GeofenceError as e:
        out("bowtie", error=str(e._result.result))
    back = await drone.geofence.download_geofence()
    out("kept", vertices=len(back.polygons[0].points))
    await drone.geofence.clear_geofence()
    out("cleared", items=len(await drone.mission_raw.download_geofence()))
    lat, lon = offset(home.latitude_deg, home.longitude_deg, 30.0, 0.0)
    rally = [RawItem(0, 6, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, int(round(lat * 1e7)), int(round(lon * 1e7)), 10.0, 2)]
    await drone.mission_raw.upload_rally_points(rally)
    points = await drone.mission_raw.download_rallypoints()
    out("rally", count=len(points), command=points[0].command, z=points[0].z)


'''


def run(tmp_path, instance: int, vehicle, timeout: float) -> dict:
    """The scenario in a subprocess of its own session (mavsdk-grpc can hang at exit): each step it reached."""
    return run_scenario(tmp_path, "geofence", instance, vehicle, timeout, SCENARIO)


def test_mavsdk_uploads_downloads_and_clears_a_fence_and_rally_points(spawn, tmp_path):
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    t0 = time.monotonic()
    s = run(tmp_path, inst, vehicle, timeout=60)
    report = s["_report"]
    print(f"upload_geofence of 50 vertices + 1 circle: {s['uploaded']['seconds']:.3f} s to its ACK "
          f"(scenario {time.monotonic() - t0:.1f} s)")
    assert s["uploaded"]["seconds"] < 5.0, report
    d = s["downloaded"]
    assert (d["polygons"], d["vertices"], d["circles"]) == (1, 50, 1) and math.isclose(d["radius"], 5.0), report
    assert s["bowtie"]["error"] is not None and s["kept"]["vertices"] == 50, report  # refused; the old one stays
    assert s["cleared"]["items"] == 0, report
    assert s["rally"] == {"t": s["rally"]["t"], "count": 1, "command": 5100, "z": 10.0}, report
