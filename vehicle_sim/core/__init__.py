"""The flight core: rigid-body dynamics with the rotor model, the adaptive
integral backstepping position and attitude controllers, the battery, the
physical parameters, and `control_tick` that steps them (pure: state in, state
out, no I/O, no clock). A regular install compiles this folder with mypyc
(setup.py)."""
