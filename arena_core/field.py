"""The pymunk world of one trial: ball, posts, net, walls, two robot bodies.

A fresh ``pymunk.Space`` is built for every trial, so no state leaks between
trials and a trial is a function of its seed and inputs alone. The frame is the
field frame of ``geometry.py``.

Collision categories decide who meets what:
  - posts and the goal net stop the ball and the robots;
  - the field boundary stops the robots only (a ball that leaves the field is
    judged by the referee, not bounced back);
  - the penalty box walls stop the keeper only: the rule that the goalkeeper may
    not leave the box is a wall it cannot walk through.
"""

from __future__ import annotations

from dataclasses import dataclass

import pymunk

from arena_core.geometry import FieldGeometry

CAT_BALL = 0b0001
CAT_STRIKER = 0b0010
CAT_KEEPER = 0b0100
CAT_POST = 0b1000
CAT_ROBOT_WALL = 0b1_0000
CAT_KEEPER_WALL = 0b10_0000

ROBOT_MASS = 5.2  # kg, a NAO H25
BALL_MASS = 0.055  # kg, a street hockey ball
LEG_RADIUS = 0.04  # m, half the thickness of a diving keeper's leg

# pymunk collision types, for the referee's contact callbacks.
CT_BALL = 1
CT_KEEPER = 2
CT_STRIKER = 3
CT_POST = 4


@dataclass(slots=True)
class FieldBodies:
    space: pymunk.Space
    ball: pymunk.Body
    striker: pymunk.Body
    keeper: pymunk.Body
    keeper_shape: pymunk.Circle


def _static_segments(
    space: pymunk.Space,
    points: list[tuple[tuple[float, float], tuple[float, float]]],
    category: int,
    mask: int,
    radius: float = 0.01,
    elasticity: float = 0.2,
) -> None:
    body = space.static_body
    for a, b in points:
        seg = pymunk.Segment(body, a, b, radius)
        seg.elasticity = elasticity
        seg.friction = 0.5
        seg.filter = pymunk.ShapeFilter(categories=category, mask=mask)
        space.add(seg)


def _robot(
    space: pymunk.Space, pose: tuple[float, float, float], radius: float, cat: int
) -> tuple[pymunk.Body, pymunk.Circle]:
    body = pymunk.Body(ROBOT_MASS, float("inf"))
    body.position = (pose[0], pose[1])
    body.angle = pose[2]
    shape = pymunk.Circle(body, radius)
    shape.elasticity = 0.1
    shape.friction = 0.6
    everything = CAT_BALL | CAT_STRIKER | CAT_KEEPER | CAT_POST | CAT_ROBOT_WALL
    mask = everything | (CAT_KEEPER_WALL if cat == CAT_KEEPER else 0)
    shape.filter = pymunk.ShapeFilter(categories=cat, mask=mask)
    shape.collision_type = CT_KEEPER if cat == CAT_KEEPER else CT_STRIKER
    space.add(body, shape)
    return body, shape


def build_field(g: FieldGeometry) -> FieldBodies:
    """Build the space with both robots at their start poses and the ball on the mark."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.iterations = 10
    # pymunk's default slop (0.1) assumes pixel units; in metres it would let
    # bodies sink 10 cm into each other.
    space.collision_slop = 0.001
    gl = g.goal_line_x
    hg = g.half_goal
    outer = hg + 2 * g.post_radius

    for cx, cy in g.post_centres:
        post = pymunk.Circle(space.static_body, g.post_radius, (cx, cy))
        post.elasticity = 0.5
        post.friction = 0.3
        post.filter = pymunk.ShapeFilter(categories=CAT_POST)
        post.collision_type = CT_POST
        space.add(post)

    # The net: back and sides of the goal, stops the ball and the robots.
    net = [
        ((gl, outer), (gl + g.goal_depth, outer)),
        ((gl, -outer), (gl + g.goal_depth, -outer)),
        ((gl + g.goal_depth, -outer), (gl + g.goal_depth, outer)),
    ]
    _static_segments(space, net, CAT_POST, CAT_BALL | CAT_STRIKER | CAT_KEEPER, elasticity=0.05)

    # Field boundary for robots. The half field behind the centre line is open
    # play area too; robots stay within the whole field.
    hx, hy = g.field_length / 2.0, g.field_width / 2.0
    bound = [
        ((-hx, -hy), (hx, -hy)),
        ((hx, -hy), (hx, hy)),
        ((hx, hy), (-hx, hy)),
        ((-hx, hy), (-hx, -hy)),
    ]
    _static_segments(space, bound, CAT_ROBOT_WALL, CAT_STRIKER | CAT_KEEPER)

    # Penalty box walls for the keeper only, the goal line included.
    bx, bw = g.box_x_min, g.box_half_width
    box = [
        ((bx, -bw), (bx, bw)),
        ((bx, bw), (gl, bw)),
        ((bx, -bw), (gl, -bw)),
        ((gl, -bw), (gl, bw)),
    ]
    _static_segments(space, box, CAT_KEEPER_WALL, CAT_KEEPER)

    striker, _ = _robot(space, g.striker_start, g.robot_radius, CAT_STRIKER)
    keeper, keeper_shape = _robot(space, g.keeper_start, g.robot_radius, CAT_KEEPER)

    ball = pymunk.Body(BALL_MASS, pymunk.moment_for_circle(BALL_MASS, 0, g.ball_radius))
    ball.position = g.penalty_mark
    ball_shape = pymunk.Circle(ball, g.ball_radius)
    ball_shape.elasticity = 0.6
    ball_shape.friction = 0.2
    ball_shape.filter = pymunk.ShapeFilter(
        categories=CAT_BALL, mask=CAT_STRIKER | CAT_KEEPER | CAT_POST
    )
    ball_shape.collision_type = CT_BALL
    space.add(ball, ball_shape)
    return FieldBodies(space, ball, striker, keeper, keeper_shape)


def release_field(bodies: FieldBodies) -> None:
    """Break pymunk's reference cycles in a field that will never be stepped again.

    Every pymunk Body, Shape and CollisionHandler holds a cffi handle to itself
    (the C side's user data), and a space and its collision handlers hold each
    other: a trial's field is a cycle that reference counting never frees. The
    server makes full collections rare (``server.app.FULL_COLLECTION_EVERY``: they
    stop every match), so fields piled up: 23 KB a trial, about 1 MB a second
    for a lockstep match of agents, for 20 minutes and more between two full
    collections. Dropping the self-handles and the handler table lets reference
    counting free the field at once. pymunk 7.3 (pinned) names these attributes;
    tests/core/test_field_release.py fails if a played trial leaves a cycle.

    Only for a field nobody steps, queries or reads again: a collision callback
    or a shape query after this would dereference a freed handle.
    """
    space = bodies.space
    for body in (*space.bodies, space.static_body):
        body._data_handle = None
    for shape in space.shapes:
        shape._h = None
    for handler in space._handlers.values():
        handler._userData = None
    space._handlers.clear()


def add_dive_leg(bodies: FieldBodies, g: FieldGeometry, side: int) -> None:
    """Put the diving keeper's leg on the ground, to its ``side`` (+1 its left, -1 its right).

    The leg is a capsule from the keeper's centre along its own y axis that
    reaches ``dive_reach`` beyond the body.
    """
    reach = g.robot_radius + g.dive_reach - LEG_RADIUS
    leg = pymunk.Segment(bodies.keeper, (0.0, 0.0), (0.0, side * reach), LEG_RADIUS)
    leg.elasticity = 0.2
    leg.friction = 0.6
    leg.filter = bodies.keeper_shape.filter
    leg.collision_type = CT_KEEPER
    bodies.space.add(leg)
