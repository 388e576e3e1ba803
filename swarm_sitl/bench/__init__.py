"""`swarm-sitl bench`: benchmarks that print their figures with the machine they ran on.

- `swarm_sitl.bench.core`: the pure core (vehicle-steps per second, the paper
  scenarios in process, the nearest-point query).
- `swarm_sitl.bench.sitl`: real processes (lockstep beside in-process, real-time
  launches of growing fleets) and `swarm_sitl.bench.web`, the browser view's cost.
- `swarm_sitl.bench.obstacles`: the nearest-point query on growing meshes.
"""

from __future__ import annotations

import os
import platform

import numpy as np

from vehicle_sim import flight_core_build


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} logical cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}, {platform.system()} {platform.release()}, "
        f"flight core {flight_core_build()}"
    )


