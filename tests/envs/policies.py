"""Policies for the tests: plain functions of the observation vector (agents/policy.py)."""

from __future__ import annotations

import math

import numpy as np


def track_ball(obs: np.ndarray) -> list[float]:
    """A keeper that side-steps to the ball's y, faces the striker's end, dives at a shot."""
    x, y, theta = obs[0], obs[1], obs[2]
    ball_y, ball_vx, ball_vy, kicked = obs[7], obs[8], obs[9], obs[10]
    vx, vy = 0.0, 4.0 * (ball_y - y)  # wanted velocity in the field frame, as a fraction
    c, s = math.cos(theta), math.sin(theta)
    dx, dy = c * vx + s * vy, -s * vx + c * vy  # into the robot's own frame
    turn = math.remainder(math.pi - theta, 2 * math.pi)
    dive = 0.0
    if kicked and ball_vx > 0.3:
        t_arrive = (x - obs[6]) / ball_vx
        miss = ball_y + ball_vy * t_arrive - y  # field y of the ball at the keeper's line
        if abs(miss) > 0.15:
            dive = 1.0 if c * miss > 0 else -1.0  # the own frame's +y is (-s, c) in the field's
    return [dx, dy, 2.0 * turn, dive]


def wrong_size(obs: np.ndarray) -> list[float]:
    return [0.0, 0.0]


SEEN: list[float] = []  # the observation times record_t was called with


def record_t(obs: np.ndarray) -> list[float]:
    """``track_ball``, noting when it is asked (the observation's t)."""
    SEEN.append(float(obs[12]))
    return track_ball(obs)
