"""Wire conventions shared by every swarm-sitl process: the one home of each of them.

- `protocol.keys`: zenoh key expressions (`swarm/<fleet>/...`).
- `protocol.payloads`: msgspec/msgpack schemas of every zenoh payload.
- `protocol.mavlink`: MAVLink 2 ids, PX4 custom modes, bytewise parameters.
- `protocol.ports`: the PX4-style UDP/TCP port plan.
- `protocol.frames`: ENU/NED, FLU/FRD and local/geodetic conversions.
- `protocol.session`: how zenoh sessions are opened (the I/O shell of this package).

The first five are pure: importing or calling them opens no socket and reads no
clock, except `protocol.ports.free_port_offset`, which binds short-lived test
sockets. This package imports none of its submodules, so `import protocol.keys`
does not pull in pymavlink, numpy or zenoh.
"""
