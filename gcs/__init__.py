"""The ground station: a viser web page fed by zenoh telemetry, commanding the vehicles over MAVLink."""
