"""flightstack for users' own tests: a pytest plugin (flightstack.testing.plugin, loaded by pytest through the
`pytest11` entry point when flightstack is installed) with a `vehicle` fixture and a `fleet` factory, each an isolated
simulator + flight core on reserved instances and ports, flown as fast as it goes, waited on in simulated time, and
torn down with no process left; the logs are kept, and attached to the report of a test that failed.
docs/testing-your-code.md shows it in use, with a CI workflow."""

from flightstack.testing.vehicle import SitlVehicle, Up, VehicleError, start, start_fleet

__all__ = ["SitlVehicle", "Up", "VehicleError", "start", "start_fleet"]
