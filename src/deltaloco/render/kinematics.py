"""Forward kinematics of the robot's legs from its MJCF asset, for drawing (numpy, no simulator).

The simulator exposes the base pose and the joint angles; the leg segments are recomputed here from the
asset's body tree: every body below the base is placed at ``parent * (pos, quat) * R(axis, q)`` with the
hinge at the body origin (true for every MJCF whose joints omit ``pos``; a non-zero joint ``pos`` is
rejected). Per leg the key points are the hip, thigh and calf body origins and the foot geom centre.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)`` in (x, y, z, w) order."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations ``(N, 3, 3)`` about the unit ``axis (3,)`` by ``angle (N,)`` [rad] (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def _vec(text: str | None, default: Sequence[float]) -> np.ndarray:
    return np.array([float(v) for v in text.split()] if text else list(default), dtype=np.float64)


@dataclass(frozen=True)
class _Body:
    name: str
    parent: int  # index into the body list, -1 for the base
    pos: np.ndarray  # (3,) in the parent frame [m]
    rot: np.ndarray  # (3, 3) in the parent frame
    joint: int  # index into the 12 actuated joints, -1 if fixed to its parent
    axis: np.ndarray  # (3,) hinge axis in the body frame


class LegKinematics:
    """Leg key points of a quadruped MJCF: :meth:`points` -> ``(N, 4 legs, 4 points, 3)`` world [m].

    Args:
        asset: MJCF file.
        base_body: the floating base body name.
        joint_names: the 12 actuated joints in deltaloco's order (FL, FR, RL, RR x hip, thigh, calf).
        foot_geoms: the 4 foot geoms, foot order FL, FR, RL, RR.
    """

    def __init__(
        self, *, asset: str | Path, base_body: str, joint_names: Sequence[str], foot_geoms: Sequence[str]
    ) -> None:
        path = Path(asset)
        if path.suffix != ".xml":
            raise ValueError(f"the renderer reads MJCF assets (.xml) only, got {path}")
        root = ET.parse(path).getroot()
        base = next((b for b in root.iter("body") if b.get("name") == base_body), None)
        if base is None:
            names = [b.get("name") for b in root.iter("body")]
            raise ValueError(f"base body {base_body!r} not in {path}; bodies: {names}")
        joints = list(joint_names)
        self.bodies: list[_Body] = []
        index: dict[str, int] = {}
        feet: dict[str, tuple[int, np.ndarray]] = {}

        def visit(elem: ET.Element, parent: int) -> None:
            for child in elem.findall("body"):
                hinge = [j for j in child.findall("joint") if j.get("name") in joints]
                if hinge and np.any(_vec(hinge[0].get("pos"), (0, 0, 0)) != 0):
                    raise ValueError(f"joint {hinge[0].get('name')!r} has a pos offset; not supported")
                w, x, y, z = _vec(child.get("quat"), (1, 0, 0, 0))  # MJCF quaternions are (w, x, y, z)
                body = _Body(
                    name=str(child.get("name")),
                    parent=parent,
                    pos=_vec(child.get("pos"), (0, 0, 0)),
                    rot=quat_to_matrix(np.array([x, y, z, w]) / np.linalg.norm([x, y, z, w])),
                    joint=joints.index(hinge[0].get("name")) if hinge else -1,
                    axis=_vec(hinge[0].get("axis") if hinge else None, (0, 0, 1)),
                )
                self.bodies.append(body)
                me = len(self.bodies) - 1
                index[body.name] = me
                for geom in child.findall("geom"):
                    if geom.get("name") in foot_geoms:
                        feet[str(geom.get("name"))] = (me, _vec(geom.get("pos"), (0, 0, 0)))
                visit(child, me)

        visit(base, -1)
        found = {b.joint for b in self.bodies if b.joint >= 0}
        missing = [joints[i] for i in range(len(joints)) if i not in found]
        if missing or len(feet) != len(foot_geoms):
            raise ValueError(
                f"{path}: joints {missing} or foot geoms {sorted(set(foot_geoms) - set(feet))} not found"
            )
        joint_body = {b.joint: i for i, b in enumerate(self.bodies) if b.joint >= 0}
        # Leg l: the bodies of its hip, thigh, calf joints, then its foot geom.
        self.leg_bodies = [[joint_body[3 * leg + k] for k in range(3)] for leg in range(4)]
        self.feet = [feet[str(g)] for g in foot_geoms]

    def points(self, base_pos: np.ndarray, base_quat: np.ndarray, joint_pos: np.ndarray) -> np.ndarray:
        """Key points ``(N, 4, 4, 3)`` [m, world]: per leg hip, thigh, calf origin and foot centre.

        Args:
            base_pos: ``(N, 3)`` [m]; base_quat: ``(N, 4)`` (x, y, z, w); joint_pos: ``(N, 12)`` [rad].
        """
        base_pos = np.asarray(base_pos, np.float64)
        q = np.asarray(joint_pos, np.float64)
        rot_w = [np.empty(0)] * len(self.bodies)
        pos_w = [np.empty(0)] * len(self.bodies)
        base_rot = quat_to_matrix(base_quat)
        for i, b in enumerate(self.bodies):  # the ~13 bodies of the tree, parents first; vectorised over N
            prot, ppos = (base_rot, base_pos) if b.parent < 0 else (rot_w[b.parent], pos_w[b.parent])
            pos_w[i] = ppos + np.einsum("nij,j->ni", prot, b.pos)
            r = prot @ b.rot
            if b.joint >= 0:
                r = r @ axis_angle_matrix(b.axis, q[:, b.joint])
            rot_w[i] = r
        legs = []
        for leg, (body, offset) in zip(self.leg_bodies, self.feet):
            foot = pos_w[body] + np.einsum("nij,j->ni", rot_w[body], offset)
            legs.append(np.stack([pos_w[k] for k in leg] + [foot], axis=1))
        return np.stack(legs, axis=1)
