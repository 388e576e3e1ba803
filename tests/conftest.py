"""Shared fixtures. Tests import the project from the source tree."""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# Parallel workers (pytest-xdist) draw port offsets from disjoint shares: the
# binding check of free_port_offset cannot see an offset another worker has
# chosen but whose processes have not bound yet (a second or so of start-up),
# and two runs on one port plan hear each other's vehicles.
_worker = os.environ.get("PYTEST_XDIST_WORKER", "")
_workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
if _worker.startswith("gw") and _workers > 1:
    from protocol import ports

    _index = int(_worker.removeprefix("gw"))
    ports.offset_candidates = ports.DEFAULT_OFFSET_CANDIDATES[_index::_workers]

# CI runs the property tests with a fixed seed so that a run is reproducible;
# locally hypothesis explores new examples every time.
if os.environ.get("CI"):
    from hypothesis import settings

    settings.register_profile("ci", derandomize=True, print_blob=True)
    settings.load_profile("ci")
