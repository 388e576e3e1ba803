"""The world a formation flies in, as files and pure values: scenario files
(`world.scenario`), the virtual leader and the formation schedule
(`world.leader`), obstacle meshes and their signed distance (`world.obstacles`),
the built-in scenarios (`world/scenarios/`) and meshes (`world/meshes/`), and
generated fleets (`world.fleets`). The ground station, the results pipeline
and the vehicles read it; it imports only the flight core's parameter types
(`vehicle_sim.core`, `vehicle_sim.formation`) and opens no socket."""
