"""Vectorized point-mass flight of every vehicle at once: bounded speed, bounded acceleration.

Each vehicle flies straight at its goal. The commanded speed is min(speed cap, sqrt(2 a d)), the
braking curve, and the change of velocity per tick is bounded by a * dt, so a leg that starts at
rest ends at rest after the trapezoidal (or triangular) profile of swarmlink.flightmodel: the plan's
times are the times flown, to within a tick or two. Solid boxes stop a vehicle at their boundary.
All state is numpy arrays indexed by vehicle; the per-vehicle logic above it only reads and sets
goals, caps and flags.
"""
from __future__ import annotations

import numpy as np

from swarmlink.flightmodel import segments_blocked

G = 9.80665
HOVER_AMPS = 12.0          # current drawn in a hover; rises with speed
IDLE_AMPS = 0.6            # armed on the ground
CELLS = 4


class Fleet:
    """State arrays of n vehicles. Positions ENU metres; the caller owns goals and caps."""

    def __init__(self, homes: np.ndarray, cruise: np.ndarray, accel: np.ndarray, capacity_mah: np.ndarray,
                 obstacles: list[tuple[tuple[float, float, float], tuple[float, float, float]]] = ()):
        n = len(homes)
        self.n = n
        self.pos = np.array(homes, dtype=float).reshape(n, 3)
        self.vel = np.zeros((n, 3))
        self.acc = np.zeros((n, 3))
        self.goal = self.pos.copy()
        self.moving = np.zeros(n, bool)       # has a goal it is flying to
        self.vmax = np.array(cruise, dtype=float)     # speed cap of the current leg
        self.amax = np.array(accel, dtype=float)
        self.factor = np.ones(n)              # 'slow' disturbance
        self.held = np.zeros(n, bool)         # 'hold' disturbance: brake and stay
        self.frozen = np.zeros(n, bool)       # failed: no motion at all
        self.armed = np.zeros(n, bool)
        self.blocked = np.zeros(n, bool)      # stopped at an obstacle boundary
        self.yaw = np.zeros(n)                # rad, from north, clockwise (heading)
        self.capacity = np.array(capacity_mah, dtype=float)
        self.used_mah = np.zeros(n)
        self.amps = np.zeros(n)
        self.distance = np.zeros(n)           # flown, m
        if len(obstacles):
            self.box_min = np.array([b[0] for b in obstacles], float)
            self.box_max = np.array([b[1] for b in obstacles], float)
        else:
            self.box_min = self.box_max = None

    # -- queries ---------------------------------------------------------------------------
    @property
    def airborne(self) -> np.ndarray:
        return self.pos[:, 2] > 0.05

    def battery_fraction(self) -> np.ndarray:
        return np.clip(1.0 - self.used_mah / self.capacity, 0.0, 1.0)

    def voltage(self) -> np.ndarray:
        return CELLS * (3.5 + 0.7 * self.battery_fraction()) - 0.01 * self.amps

    def inside_obstacle(self, p: np.ndarray, strict: bool = False) -> np.ndarray:
        """For points (k, 3): which lie inside any box (on its faces too, unless strict)."""
        if self.box_min is None:
            return np.zeros(len(p), bool)
        q = p[:, None, :]
        if strict:
            return np.any(np.all((q > self.box_min) & (q < self.box_max), axis=2), axis=1)
        return np.any(np.all((q >= self.box_min) & (q <= self.box_max), axis=2), axis=1)

    def blocked_moves(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Which straight moves p -> q enter a box's interior (checked as segments: no tunnelling through
        thin boxes). A vehicle already inside (e.g. a home in a box) may fly out."""
        if self.box_min is None:
            return np.zeros(len(p), bool)
        return segments_blocked(p, q, self.box_min, self.box_max) & ~self.inside_obstacle(p, strict=True)

    # -- commands --------------------------------------------------------------------------
    def go(self, i: int, goal, vmax: float | None = None) -> None:
        self.goal[i] = goal
        self.moving[i] = True
        self.blocked[i] = False
        if vmax is not None:
            self.vmax[i] = vmax

    def stop(self, i: int) -> None:
        """Brake where it is (the goal becomes the current position)."""
        self.goal[i] = self.pos[i]
        self.moving[i] = True

    # -- the step --------------------------------------------------------------------------
    def step(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance dt seconds. Returns (indices that arrived at their goal, indices newly blocked)."""
        act = self.moving & ~self.frozen
        idx = np.nonzero(act)[0]
        arrived = blocked_new = np.zeros(0, int)
        self.acc[:] = 0.0
        if len(idx):
            pos, vel = self.pos[idx], self.vel[idx]
            d = self.goal[idx] - pos
            dist = np.sqrt(np.einsum("ij,ij->i", d, d))
            amax = self.amax[idx]
            vlim = self.vmax[idx] * self.factor[idx]
            vlim[self.held[idx]] = 0.0
            with np.errstate(invalid="ignore", divide="ignore"):
                u = np.where(dist[:, None] > 1e-9, d / dist[:, None], 0.0)
            # The speed at the END of this tick that lies on the braking curve v = sqrt(2 a d') after
            # moving (v0 + v1) / 2 * dt: the positive root of v1^2 + a dt v1 - 2 a (d - v0 dt / 2) = 0.
            v0 = np.einsum("ij,ij->i", vel, u)
            adt = amax * dt
            disc = adt * adt + 8.0 * amax * np.maximum(dist - 0.5 * v0 * dt, 0.0)
            vcmd = np.minimum(vlim, 0.5 * (np.sqrt(disc) - adt))
            dv = u * vcmd[:, None] - vel
            dvn = np.sqrt(np.einsum("ij,ij->i", dv, dv))
            lim = amax * dt
            scale = np.where(dvn > lim, lim / np.maximum(dvn, 1e-12), 1.0)
            vnew = vel + dv * scale[:, None]
            step = 0.5 * (vel + vnew) * dt
            along = np.einsum("ij,ij->i", step, u)
            arrive = (dist < 1e-3) | ((along >= dist) & (vlim > 0)) | ((dist < 0.02) & (np.abs(vnew).sum(1) < 0.05))
            newpos = np.where(arrive[:, None], self.goal[idx], pos + step)
            newpos[:, 2] = np.maximum(newpos[:, 2], 0.0)
            vnew[arrive] = 0.0
            hit = self.blocked_moves(pos, newpos)
            if hit.any():
                newpos[hit] = pos[hit]
                vnew[hit] = 0.0
                arrive &= ~hit
                blocked_new = idx[hit & ~self.blocked[idx]]
                self.blocked[idx[hit]] = True
            moved = newpos - pos
            self.distance[idx] += np.sqrt(np.einsum("ij,ij->i", moved, moved))
            self.acc[idx] = (vnew - vel) / dt
            self.pos[idx] = newpos
            self.vel[idx] = vnew
            hs = np.hypot(vnew[:, 0], vnew[:, 1])
            fast = hs > 0.5
            self.yaw[idx[fast]] = np.arctan2(vnew[fast, 0], vnew[fast, 1])
            arrived = idx[arrive]
            self.moving[arrived] = False
        air = self.airborne & ~self.frozen
        speed = np.sqrt(np.einsum("ij,ij->i", self.vel, self.vel))
        self.amps = np.where(air, HOVER_AMPS * (1.0 + 0.02 * speed * speed / np.maximum(self.vmax, 1.0)),
                             np.where(self.armed, IDLE_AMPS, 0.0))
        self.used_mah += self.amps * (dt / 3.6)
        return arrived, blocked_new
