"""Bus samples as Foxglove's own message types: the chair, its trail, obstacles, sonar cones.

Pure functions of samples (no server, no threads), so what the live view draws can be
checked against bus.jsonl. Frames: ``world`` (the scenario's floor plan, metres, x and y
as in the bus) and ``chair`` (the chair's body frame: x forward, y left, origin at its
centre), linked by a FrameTransform built from each ``plant/state`` sample.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    LaserScan,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    PosesInFrame,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)

from hilbench.world.ring import MAX_RANGE_M, SensorSpec
from hilbench.world.shapes import Circle, Obstacle, Polygon, Segment, ccw, ear_clip

WORLD_FRAME = "world"
CHAIR_FRAME = "chair"
#: Drawn height of obstacles and of the chair's body (the bench is 2-D: only for looks).
OBSTACLE_HEIGHT_M = 0.6
CHAIR_HEIGHT_M = 0.3
#: Points per sonar cone's arc.
CONE_ARC_POINTS = 6

CHAIR_COLOR = Color(r=0.2, g=0.45, b=0.9, a=0.6)
OUTLINE_COLOR = Color(r=0.1, g=0.2, b=0.6, a=1.0)
OBSTACLE_COLOR = Color(r=0.55, g=0.55, b=0.55, a=0.9)
NEAREST_COLOR = Color(r=1.0, g=0.55, b=0.0, a=0.95)
COLLISION_COLOR = Color(r=0.9, g=0.0, b=0.0, a=1.0)
NO_ECHO_COLOR = Color(r=0.6, g=0.6, b=0.6, a=0.12)
TEXT_COLOR = Color(r=1.0, g=1.0, b=1.0, a=1.0)
IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)


def timestamp(t: float) -> Timestamp:
    """Sim seconds as a Foxglove timestamp (negative times, a frame before t = 0, are 0)."""
    ns = max(0, round(t * 1e9))
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def sim_ns(t: float) -> int:
    """Sim seconds as the nanoseconds Foxglove's timeline shows."""
    return max(0, round(t * 1e9))


def yaw(heading: float) -> Quaternion:
    """A rotation of `heading` radians about +z (counter-clockwise seen from above)."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(heading / 2.0), w=math.cos(heading / 2.0))


def _pose(x: float, y: float, z: float = 0.0, heading: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=yaw(heading))


def chair_transform(state: dict[str, Any]) -> FrameTransform:
    """world -> chair from one ``plant/state`` sample."""
    return FrameTransform(timestamp=timestamp(state["t"]), parent_frame_id=WORLD_FRAME,
                          child_frame_id=CHAIR_FRAME,
                          translation=Vector3(x=state["x"], y=state["y"], z=0.0),
                          rotation=yaw(state["heading"]))


def trail(poses: Sequence[tuple[float, float, float]], t: float) -> PosesInFrame:
    """Where the chair has been: (x, y, heading) in the world frame, oldest first."""
    return PosesInFrame(timestamp=timestamp(t), frame_id=WORLD_FRAME,
                        poses=[_pose(x, y, 0.0, h) for x, y, h in poses])


def chair_entity(length: float, width: float, t: float) -> SceneEntity:
    """The chair's body and outline in its own frame, with an arrow pointing forward."""
    hl, hw = length / 2.0, width / 2.0
    corners = [Point3(x=hl, y=-hw, z=0.01), Point3(x=hl, y=hw, z=0.01),
               Point3(x=-hl, y=hw, z=0.01), Point3(x=-hl, y=-hw, z=0.01)]
    return SceneEntity(
        timestamp=timestamp(t), frame_id=CHAIR_FRAME, id="chair", frame_locked=True,
        cubes=[CubePrimitive(pose=_pose(0.0, 0.0, CHAIR_HEIGHT_M / 2.0),
                             size=Vector3(x=length, y=width, z=CHAIR_HEIGHT_M),
                             color=CHAIR_COLOR)],
        lines=[LinePrimitive(type=LinePrimitiveLineType.LineLoop, thickness=0.02,
                             points=corners, color=OUTLINE_COLOR)],
        arrows=[ArrowPrimitive(pose=_pose(0.0, 0.0, CHAIR_HEIGHT_M + 0.02),
                               shaft_length=hl * 0.8, shaft_diameter=0.04, head_length=0.15,
                               head_diameter=0.1, color=OUTLINE_COLOR)])


def obstacle_entity(index: int, obstacle: Obstacle, t: float, nearest: bool) -> SceneEntity:
    """One obstacle in the world frame (id ``obstacle/<index>``); the nearest one in orange."""
    color = NEAREST_COLOR if nearest else OBSTACLE_COLOR
    h = OBSTACLE_HEIGHT_M
    cubes: list[CubePrimitive] = []
    cylinders: list[CylinderPrimitive] = []
    triangles: list[TriangleListPrimitive] = []
    lines: list[LinePrimitive] = []
    if isinstance(obstacle, Circle):
        d = 2.0 * obstacle.radius
        cylinders.append(CylinderPrimitive(pose=_pose(obstacle.x, obstacle.y, h / 2.0),
                                           size=Vector3(x=d, y=d, z=h), bottom_scale=1.0,
                                           top_scale=1.0, color=color))
    elif isinstance(obstacle, Segment):
        dx, dy = obstacle.x1 - obstacle.x0, obstacle.y1 - obstacle.y0
        thick = max(obstacle.thickness, 0.02)
        cubes.append(CubePrimitive(
            pose=_pose((obstacle.x0 + obstacle.x1) / 2.0, (obstacle.y0 + obstacle.y1) / 2.0,
                       h / 2.0, math.atan2(dy, dx)),
            size=Vector3(x=math.hypot(dx, dy), y=thick, z=h), color=color))
        if obstacle.thickness > 0.0:  # a capsule: rounded ends
            cylinders.extend(CylinderPrimitive(pose=_pose(x, y, h / 2.0),
                                               size=Vector3(x=thick, y=thick, z=h),
                                               bottom_scale=1.0, top_scale=1.0, color=color)
                             for x, y in ((obstacle.x0, obstacle.y0), (obstacle.x1, obstacle.y1)))
    elif isinstance(obstacle, Polygon):
        ring = ccw(np.asarray(obstacle.points, dtype=float))
        points = [Point3(x=float(x), y=float(y), z=h) for x, y in ring]
        triangles.append(TriangleListPrimitive(
            points=[points[i] for tri in ear_clip(ring) for i in tri], color=color))
        lines.append(LinePrimitive(type=LinePrimitiveLineType.LineLoop, thickness=0.02,
                                   points=[Point3(x=p.x, y=p.y, z=0.0) for p in points],
                                   color=color))
    return SceneEntity(timestamp=timestamp(t), frame_id=WORLD_FRAME, id=f"obstacle/{index}",
                       cubes=cubes, cylinders=cylinders, triangles=triangles, lines=lines)


def obstacle_entities(obstacles: Sequence[Obstacle], t: float,
                      nearest: int | None) -> list[SceneEntity]:
    """Every obstacle's entity, the nearest one in orange."""
    return [obstacle_entity(i, o, t, i == nearest) for i, o in enumerate(obstacles)]


def obstacle_deletions(count: int, shown: int, t: float) -> list[SceneEntityDeletion]:
    """Deletions of the obstacles beyond the world's `count` that were `shown` before (an
    obstacle removed mid-run)."""
    return [SceneEntityDeletion(timestamp=timestamp(t), type=SceneEntityDeletionType.MatchingId,
                                id=f"obstacle/{i}") for i in range(count, shown)]


def cone_color(distance: float | None) -> Color:
    """Red near, green far; faint grey for no echo."""
    if distance is None:
        return NO_ECHO_COLOR
    k = min(1.0, max(0.0, distance / MAX_RANGE_M))
    return Color(r=1.0 - k, g=k, b=0.1, a=0.45)


def sonar_entity(ring: Sequence[SensorSpec], readings: Sequence[float | None],
                 t: float) -> SceneEntity:
    """The sensors' cones in the chair frame, each as long as its current reading (or the
    ring's maximum range, faint, for no echo)."""
    triangles = []
    for sensor, d in zip(ring, readings, strict=False):
        r = MAX_RANGE_M if d is None else float(d)
        apex = Point3(x=sensor.x, y=sensor.y, z=0.05)
        arc = [Point3(x=sensor.x + r * math.cos(a), y=sensor.y + r * math.sin(a), z=0.05)
               for a in np.linspace(sensor.bearing - sensor.fov / 2.0,
                                    sensor.bearing + sensor.fov / 2.0, CONE_ARC_POINTS)]
        points = [p for a, b in itertools.pairwise(arc) for p in (apex, a, b)]
        triangles.append(TriangleListPrimitive(points=points, color=cone_color(d)))
    return SceneEntity(timestamp=timestamp(t), frame_id=CHAIR_FRAME, id="sonar",
                       frame_locked=True, triangles=triangles)


def sonar_scan(ring: Sequence[SensorSpec], readings: Sequence[float | None],
               t: float) -> LaserScan:
    """The ring's readings as a LaserScan from the chair's centre: each sensor sits on the
    outline on its own bearing's ray, so range = the mount's distance + the reading (inf: no
    echo). Sensors are evenly spaced, as LaserScan requires."""
    ranges = [math.hypot(s.x, s.y) + float(d) if d is not None else math.inf
              for s, d in zip(ring, readings, strict=False)]
    n = len(ranges)
    start = ring[0].bearing if ring else 0.0
    step = 2.0 * math.pi / n if n else 0.0
    return LaserScan(timestamp=timestamp(t), frame_id=CHAIR_FRAME, pose=_pose(0.0, 0.0, 0.05),
                     start_angle=start, end_angle=start + step * (n - 1), ranges=ranges)


def nearest_entity(contact: dict[str, Any]) -> SceneEntity:
    """A label over the chair: clearance to the nearest obstacle, red once touching; the
    outline where it touched, in the world frame, after a collision."""
    t = float(contact["t"])
    collided = bool(contact.get("collided"))
    text = (f"COLLISION with obstacle {contact.get('obstacle')}" if collided else
            f"nearest: obstacle {contact.get('obstacle')}, {contact['clearance']:.2f} m")
    lines = []
    outline = contact.get("outline")
    if collided and outline:
        # The label's entity is chair-locked; the touching outline goes in chair coordinates
        # of the same sample: the chair's own outline, drawn red.
        c, s = math.cos(contact["heading"]), math.sin(contact["heading"])
        pts = []
        for x, y in outline:
            dx, dy = x - contact["x"], y - contact["y"]
            pts.append(Point3(x=c * dx + s * dy, y=-s * dx + c * dy, z=0.02))
        lines.append(LinePrimitive(type=LinePrimitiveLineType.LineLoop, thickness=0.05,
                                   points=pts, color=COLLISION_COLOR))
    return SceneEntity(
        timestamp=timestamp(t), frame_id=CHAIR_FRAME, id="nearest", frame_locked=True,
        lines=lines,
        texts=[TextPrimitive(pose=_pose(0.0, 0.0, CHAIR_HEIGHT_M + 0.4), billboard=True,
                             font_size=14.0, scale_invariant=True,
                             color=COLLISION_COLOR if collided else TEXT_COLOR, text=text)])


def scene(entities: Sequence[SceneEntity],
          deletions: Sequence[SceneEntityDeletion] = ()) -> SceneUpdate:
    """A SceneUpdate that deletes `deletions`, then adds or replaces `entities`."""
    return SceneUpdate(entities=list(entities), deletions=list(deletions))


def clear_scene(t: float) -> SceneUpdate:
    """Delete every entity (a new run starts)."""
    return SceneUpdate(deletions=[SceneEntityDeletion(timestamp=timestamp(t),
                                                      type=SceneEntityDeletionType.All)])
