"""Trajectory arrays for the metrics' tests: the few that compute_metrics needs,
around given body and agent positions (bodies on their slots, standing still)."""

from __future__ import annotations

from typing import Any

import numpy as np


def trajectory_arrays(pos: np.ndarray, agent: np.ndarray, **extra: Any) -> dict[str, Any]:
    """A trajectory.npz-like mapping at 50 Hz; `extra` adds or replaces arrays
    (obstacles, flags)."""
    samples, n = pos.shape[:2]
    return {
        "t": np.arange(samples) * 0.02,
        "pos_enu_m": pos,
        "vel_enu_mps": np.zeros_like(pos),
        "slot_enu_m": pos.copy(),
        "leader_pos_enu_m": np.zeros((samples, 3)),
        "avoiding": np.zeros((samples, n), dtype=bool),
        "agent_pos_enu_m": agent,
        **extra,
    }
