"""The bus in Foxglove's own schemas: one mapping for the live view (``uuv foxglove``) and for
recordings (``uuv record``), so a recording opens in Foxglove with the same panels.

Messages are JSON objects of Foxglove's well-known schemas (``foxglove.PoseInFrame``,
``foxglove.SceneUpdate``, ``foxglove.Grid``, ``foxglove.Log``, ``foxglove.FrameTransforms``),
which Foxglove's 3D, Log and Plot panels display without further set-up; the project's own messages
are published beside them as they are (topic = bus key, JSON), for plotting their fields.

Frames: ``ned`` is the vehicle's local frame (docs/ICD.md); a static ``world`` (ENU, z up, as
Foxglove's 3D panel expects) → ``ned`` transform is published on ``/tf``. No IO here: a
:class:`FoxgloveMapper` turns decoded bus messages into ``(topic, schema name, JSON object)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from protocol.messages import CurrentEstimate, Event, Message, NavState, Plan, Truth

FRAME = "ned"
WORLD = "world"
LOG_LEVELS = {"info": 2, "warning": 3, "error": 4}  # foxglove.LogLevel INFO, WARNING, ERROR
#: rotation taking ned vectors into world (ENU): x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned
NED_TO_ENU = {"x": math.sqrt(0.5), "y": math.sqrt(0.5), "z": 0.0, "w": 0.0}

#: minimal JSON Schemas of the Foxglove types used (Foxglove recognises them by name)
_OBJ = {"type": "object"}
SCHEMAS: dict[str, dict[str, Any]] = {
    name: {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": name, "type": "object",
           "properties": props}
    for name, props in {
        "foxglove.PoseInFrame": {"timestamp": _OBJ, "frame_id": {"type": "string"}, "pose": _OBJ},
        "foxglove.SceneUpdate": {"deletions": {"type": "array"}, "entities": {"type": "array"}},
        "foxglove.Grid": {"timestamp": _OBJ, "frame_id": {"type": "string"}, "pose": _OBJ,
                          "column_count": {"type": "integer"}, "cell_size": _OBJ,
                          "row_stride": {"type": "integer"}, "cell_stride": {"type": "integer"},
                          "fields": {"type": "array"}, "data": {"type": "string",
                                                                "contentEncoding": "base64"}},
        "foxglove.Log": {"timestamp": _OBJ, "level": {"type": "integer"}, "message": {"type": "string"},
                         "name": {"type": "string"}, "file": {"type": "string"}, "line": {"type": "integer"}},
        "foxglove.FrameTransforms": {"transforms": {"type": "array"}},
    }.items()
}


def stamp(t: float) -> dict[str, int]:
    sec = math.floor(t)
    return {"sec": int(sec), "nsec": int(round((t - sec) * 1e9)) % 1_000_000_000}


def vec3(v: Sequence[float]) -> dict[str, float]:
    x = list(v) + [0.0] * (3 - len(v))
    return {"x": float(x[0]), "y": float(x[1]), "z": float(x[2])}


def quaternion(roll: float, pitch: float, yaw: float) -> dict[str, float]:
    """Body attitude (ZYX Euler angles [rad]) as a quaternion."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return {"x": sr * cp * cy - cr * sp * sy, "y": cr * sp * cy + sr * cp * sy,
            "z": cr * cp * sy - sr * sp * cy, "w": cr * cp * cy + sr * sp * sy}


IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
Out = tuple[str, str, dict[str, Any]]  # topic, schema name, JSON object


def _colour(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


@dataclass
class FoxgloveMapper:
    """Maps one vehicle's bus messages to Foxglove messages; keeps the last vehicle position
    (the current arrow is drawn there)."""

    vehicle: str
    _position: tuple[float, ...] = field(default=(0.0, 0.0, 0.0))

    def topic(self, name: str) -> str:
        return f"/{self.vehicle}/{name}"

    def static(self, t: float) -> list[Out]:
        """The ``world`` → ``ned`` transform."""
        tf = {"timestamp": stamp(t), "parent_frame_id": WORLD, "child_frame_id": FRAME,
              "translation": vec3((0.0, 0.0, 0.0)), "rotation": NED_TO_ENU}
        return [("/tf", "foxglove.FrameTransforms", {"transforms": [tf]})]

    def grid(self, occ: np.ndarray, cell_size: float, origin: Sequence[float] = (0.0, 0.0, 0.0),
             t: float = 0.0) -> list[Out]:
        """A 2D occupancy map (3D maps: any obstacle in the column) as a ``foxglove.Grid`` of uint8
        (100 = obstacle), cell (i, j) centred at ``origin + (i, j) * cell_size``."""
        import base64

        occ2 = np.asarray(occ).astype(bool)
        if occ2.ndim == 3:
            occ2 = occ2.any(axis=2)
        nx, ny = occ2.shape
        data = (occ2.T.astype(np.uint8) * 100).tobytes()  # rows along y, columns along x
        o = list(origin) + [0.0] * (3 - len(origin))
        pose = {"position": vec3((o[0] - cell_size / 2, o[1] - cell_size / 2, o[2])), "orientation": IDENTITY}
        msg = {"timestamp": stamp(t), "frame_id": FRAME, "pose": pose, "column_count": nx,
               "cell_size": {"x": cell_size, "y": cell_size}, "row_stride": nx, "cell_stride": 1,
               "fields": [{"name": "occupancy", "offset": 0, "type": 1}],  # UINT8
               "data": base64.b64encode(data).decode()}
        del ny
        return [(self.topic("map"), "foxglove.Grid", msg)]

    def map(self, msg: Message) -> list[Out]:
        """Foxglove messages for one bus message (none for those shown as they are, e.g. Setpoint)."""
        out: list[Out] = []
        if isinstance(msg, NavState):
            self._position = tuple(msg.position)
            out.append((self.topic("pose"), "foxglove.PoseInFrame", {
                "timestamp": stamp(msg.stamp), "frame_id": FRAME,
                "pose": {"position": vec3(msg.position), "orientation": quaternion(*msg.attitude)}}))
        elif isinstance(msg, Truth):
            out.append((self.topic("truth/pose"), "foxglove.PoseInFrame", {
                "timestamp": stamp(msg.stamp), "frame_id": FRAME,
                "pose": {"position": vec3(msg.position), "orientation": IDENTITY}}))
        elif isinstance(msg, Plan):
            line = {"type": 0, "pose": {"position": vec3((0, 0, 0)), "orientation": IDENTITY},
                    "thickness": 0.08, "scale_invariant": False,
                    "points": [vec3(w) for w in msg.waypoints], "color": _colour(0.1, 0.1, 0.1),
                    "colors": [], "indices": []}
            out.append((self.topic("plan/scene"), "foxglove.SceneUpdate", {"deletions": [], "entities": [{
                "timestamp": stamp(msg.stamp), "frame_id": FRAME, "id": "plan", "lifetime": None,
                "frame_locked": False, "metadata": [{"key": "goal_id", "value": msg.goal_id}],
                "lines": [line], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
                "triangles": [], "texts": [], "models": []}]}))
        elif isinstance(msg, CurrentEstimate):
            out.append((self.topic("current/scene"), "foxglove.SceneUpdate",
                        {"deletions": [], "entities": [self._arrow(msg.stamp, msg.velocity)]}))
        elif isinstance(msg, Event):
            out.append((self.topic("log"), "foxglove.Log", {
                "timestamp": stamp(msg.stamp), "level": LOG_LEVELS.get(msg.level, 2),
                "message": f"{msg.kind}: {msg.message}", "name": msg.source, "file": "", "line": 0}))
        return out

    def _arrow(self, t: float, v: Sequence[float]) -> dict[str, Any]:
        speed = math.sqrt(sum(c * c for c in v))
        vx, vy, vz = (list(v) + [0.0] * 3)[:3]
        yaw, pitch = math.atan2(vy, vx), -math.atan2(vz, math.hypot(vx, vy))
        arrow = {"pose": {"position": vec3(self._position), "orientation": quaternion(0.0, pitch, yaw)},
                 "shaft_length": 2.0 * speed, "shaft_diameter": 0.06, "head_length": 0.2,
                 "head_diameter": 0.15, "color": _colour(0.0, 0.7, 0.9)}
        return {"timestamp": stamp(t), "frame_id": FRAME, "id": "current", "lifetime": None,
                "frame_locked": False, "metadata": [{"key": "speed", "value": f"{speed:.3f}"}],
                "arrows": [arrow], "lines": [], "cubes": [], "spheres": [], "cylinders": [],
                "triangles": [], "texts": [], "models": []}
