"""The `swarm-sitl` subcommands, one module per kind of job.

offline.py: in one process, no sockets (run, compare, sweep, scenarios);
fleet.py: the processes that fly over the network (vehicle, gcs, launch);
tools.py: around a flight (bench, keygen, replay, conform).
Each module has an `add_<name>(sub)` per subcommand that declares its options
and sets its handler; swarm_sitl/cli.py puts them together.
"""
