"""The leader flying a route: a polyline in the fleet's ENU frame, flown at one
speed with bounded acceleration (pure, floats; time injected).

The leader starts at rest at the first point, speeds up, flies leg by leg and
stops at the last point, where it stays. Every change of velocity (the start
0 -> v u_1, a corner v u_k -> v u_k+1, the end v u_n -> 0) is a *velocity
blend* of duration T,

    v(tau) = va + (vb - va) h(tau / T),     h(u) = 3u^2 - 2u^3,

so the velocity is C^1 and the acceleration continuous (zero at both ends of
a blend), and position and acceleration have closed forms,

    p(tau) = p0 + va tau + (vb - va) T (u^3 - u^4 / 2),
    a(tau) = (vb - va) 6 u (1 - u) / T.

The peak of |a| is 1.5 |vb - va| / T, so T = 1.5 |vb - va| / accel_max bounds the
acceleration. A corner's blend is centred on the corner: it leaves the incoming
leg T/2 before the corner and joins the outgoing one T/2 after it, so the
corner is rounded (the path passes within |dv| T / 8 of it) and the leader
never stops there. A leg must hold the halves of its two blends: one too short
is refused (`RouteError`), never flown with a larger acceleration.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from vehicle_sim.core.rotation import Vec3
from vehicle_sim.formation.law import LeaderState

_MIN_LEG_M = 1e-6


class RouteError(ValueError):
    """A route that cannot be flown as asked; `index` is the offending point."""

    def __init__(self, index: int, message: str) -> None:
        self.index = index
        super().__init__(message)


@dataclass(frozen=True)
class _Piece:
    """From t0_s on: p0 + va tau + (vb - va) T H(tau/T) while a blend lasts (T > 0),
    p0 + va tau for a cruise (T == 0)."""

    t0_s: float
    p0_enu_m: Vec3
    va_enu_mps: Vec3
    vb_enu_mps: Vec3
    blend_s: float


def _add(a: Vec3, b: Vec3, k: float = 1.0) -> Vec3:
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _eval(pc: _Piece, tau: float) -> tuple[Vec3, Vec3, Vec3]:
    if pc.blend_s <= 0.0:
        return _add(pc.p0_enu_m, pc.va_enu_mps, tau), pc.va_enu_mps, (0.0, 0.0, 0.0)
    big_t = pc.blend_s
    u = min(max(tau / big_t, 0.0), 1.0)
    dv = _sub(pc.vb_enu_mps, pc.va_enu_mps)
    pos = _add(_add(pc.p0_enu_m, pc.va_enu_mps, tau), dv, big_t * (u**3 - 0.5 * u**4))
    vel = _add(pc.va_enu_mps, dv, 3.0 * u * u - 2.0 * u**3)
    acc_k = 6.0 * u * (1.0 - u) / big_t
    return pos, vel, (dv[0] * acc_k, dv[1] * acc_k, dv[2] * acc_k)


@dataclass(frozen=True)
class RouteTrajectory:
    """A route through `points_enu_m` at `speed_mps`, |acceleration| <= `accel_max_mps2`."""

    points_enu_m: tuple[Vec3, ...]
    speed_mps: float
    accel_max_mps2: float
    pieces: tuple[_Piece, ...]
    starts_s: tuple[float, ...]
    duration_s: float
    """When the leader comes to rest at the last point."""

    @classmethod
    def build(
        cls, points_enu_m: Sequence[Sequence[float]], speed_mps: float, accel_max_mps2: float
    ) -> RouteTrajectory:
        """The route through the points (consecutive duplicates merged).

        RouteError: fewer than two distinct points, a non-finite number, a speed
        or acceleration that is not positive, or a leg too short for the blends
        at its ends (its `index` is the leg's end point in `points_enu_m`).
        """
        if not (math.isfinite(speed_mps) and speed_mps > 0.0):
            raise RouteError(0, f"speed {speed_mps!r} m/s must be a positive number")
        if not (math.isfinite(accel_max_mps2) and accel_max_mps2 > 0.0):
            raise RouteError(0, f"acceleration bound {accel_max_mps2!r} m/s^2 must be positive")
        pts: list[Vec3] = []
        where: list[int] = []
        for i, p in enumerate(points_enu_m):
            q = (float(p[0]), float(p[1]), float(p[2]))
            if not all(math.isfinite(c) for c in q):
                raise RouteError(i, f"point {q} is not finite")
            if pts and _norm(_sub(q, pts[-1])) < _MIN_LEG_M:
                continue
            pts.append(q)
            where.append(i)
        if len(pts) < 2:
            raise RouteError(0, "a route needs at least two distinct points")
        legs = [_sub(b, a) for a, b in itertools.pairwise(pts)]
        lengths = [_norm(d) for d in legs]
        vels: list[Vec3] = [
            (d[0] / n * speed_mps, d[1] / n * speed_mps, d[2] / n * speed_mps)
            for d, n in zip(legs, lengths, strict=True)
        ]
        zero: Vec3 = (0.0, 0.0, 0.0)
        # velocity before and after each of the len(pts) blends (start, corners, end)
        v_in = [zero, *vels]
        v_out = [*vels, zero]
        blends = [
            1.5 * _norm(_sub(b, a)) / accel_max_mps2 for a, b in zip(v_in, v_out, strict=True)
        ]
        # the start blend begins at the first point; its "virtual corner" is T/2 later
        pieces: list[_Piece] = []
        t, p = 0.0, pts[0]
        for k in range(len(pts)):
            t_blend = blends[k]
            if t_blend > 0.0:
                pieces.append(_Piece(t, p, v_in[k], v_out[k], t_blend))
                p = _eval(pieces[-1], t_blend)[0]
                t += t_blend
            if k == len(legs):
                break
            # cruise: the leg's time at speed less the halves of the blends at its ends
            half_in = 0.0 if k == 0 else 0.5 * blends[k]
            cruise = lengths[k] / speed_mps - half_in - 0.5 * blends[k + 1]
            if k == 0:
                cruise -= 0.5 * blends[0]  # the start blend covers v T/2 of the first leg
            if cruise < -1e-9:
                need = lengths[k] - cruise * speed_mps
                raise RouteError(
                    where[k + 1],
                    f"the leg to this point is {lengths[k]:.2f} m, too short to turn at "
                    f"{speed_mps:g} m/s with accelerations up to {accel_max_mps2:g} m/s^2 "
                    f"(its turns need {need:.2f} m): lower the speed or raise the bound",
                )
            if cruise > 0.0:
                pieces.append(_Piece(t, p, vels[k], vels[k], 0.0))
                p = _add(p, vels[k], cruise)
                t += cruise
        return cls(
            tuple(pts),
            float(speed_mps),
            float(accel_max_mps2),
            tuple(pieces),
            tuple(pc.t0_s for pc in pieces),
            t,
        )

    def at(self, t_s: float) -> LeaderState:
        """The leader at time t_s: at rest at the first point before 0, at the
        last after `duration_s` (the interface of world.leader.LeaderTrajectory)."""
        if t_s <= 0.0:
            return LeaderState(self.points_enu_m[0], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        if t_s >= self.duration_s:
            return LeaderState(self.points_enu_m[-1], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        pc = self.pieces[max(bisect.bisect_right(self.starts_s, t_s) - 1, 0)]
        return LeaderState(*_eval(pc, t_s - pc.t0_s))


@dataclass(frozen=True)
class UnloadedRoute:
    """The leader of a scenario read without its files (a vehicle process: it
    gets the leader state over zenoh and never evaluates this)."""

    plan: str

    def at(self, t_s: float) -> LeaderState:
        raise RuntimeError(
            f"the route of {self.plan!r} was not loaded (the scenario was read without files)"
        )
