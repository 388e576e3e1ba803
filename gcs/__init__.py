"""The ground station: MAVLink links to every vehicle, the virtual leader and the
formation schedule, the obstacle world over zenoh, telemetry logs and results."""
