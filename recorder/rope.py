"""The rope: a chain of capsules joined end to end, lying on the table.

Like Berkeley's rope simulator: capsule links, point-to-point joints at the link ends,
and a bending spring. The spring is a force-limited point-to-point constraint between
every second link, so it resists folding but yields to table friction: a rope laid in a
curve stays in that curve.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import NDArray


@dataclass(frozen=True)
class RopeParams:
    n_links: int = 40
    link_length_m: float = 0.02
    radius_m: float = 0.005
    link_mass_kg: float = 0.01
    friction: float = 0.9
    joint_max_force_n: float = 100.0
    bend_max_force_n: float = 0.03
    linear_damping: float = 0.5
    angular_damping: float = 0.5

    @property
    def length_m(self) -> float:
        return self.n_links * self.link_length_m


def random_centreline(
    rng: np.random.Generator, params: RopeParams, *, half_extent_m: tuple[float, float]
) -> NDArray[np.float64]:
    """Link centres (n, 3) of a random smooth, non-crossing curve inside the workspace."""
    n = params.n_links
    for _ in range(1000):
        # Heading drifts smoothly: a few low-frequency sinusoids of random phase.
        s = np.linspace(0.0, 1.0, n)
        heading = rng.uniform(-np.pi, np.pi) + sum(
            rng.normal(0.0, 0.9 / k) * np.sin(np.pi * k * s + rng.uniform(0, 2 * np.pi))
            for k in (1, 2, 3)
        )
        steps = params.link_length_m * np.stack([np.cos(heading), np.sin(heading)], axis=1)
        xy = np.cumsum(steps, axis=0)
        xy -= xy.mean(axis=0) - rng.uniform(-0.1, 0.1, size=2)
        inside = np.all(np.abs(xy) < np.asarray(half_extent_m) - 0.05)
        if inside and np.linalg.norm(xy[-1] - xy[0]) > 0.5 * params.length_m:
            z = np.full((n, 1), params.radius_m)
            return np.hstack([xy, z])
    raise RuntimeError("could not draw a rope curve inside the workspace")


class Rope:
    """The rope's bodies in one pybullet world; `remove` takes them out again."""

    def __init__(self, client_id: int, params: RopeParams, centres: NDArray[np.float64]) -> None:
        self.client_id = client_id
        self.params = params
        half = params.link_length_m / 2
        along_x = pb.getQuaternionFromEuler([0.0, np.pi / 2, 0.0])
        shape = pb.createCollisionShape(
            pb.GEOM_CAPSULE,
            radius=params.radius_m,
            height=params.link_length_m - 2 * params.radius_m,
            collisionFrameOrientation=along_x,
            physicsClientId=client_id,
        )
        visual = pb.createVisualShape(
            pb.GEOM_CAPSULE,
            radius=params.radius_m,
            length=params.link_length_m - 2 * params.radius_m,
            visualFrameOrientation=along_x,
            rgbaColor=[0.9, 0.75, 0.3, 1.0],
            physicsClientId=client_id,
        )
        headings = _headings(centres)
        self.body_ids: list[int] = []
        for centre, yaw in zip(centres, headings, strict=True):
            body = pb.createMultiBody(
                params.link_mass_kg,
                shape,
                visual,
                basePosition=centre.tolist(),
                baseOrientation=pb.getQuaternionFromEuler([0.0, 0.0, float(yaw)]),
                physicsClientId=client_id,
            )
            pb.changeDynamics(
                body,
                -1,
                lateralFriction=params.friction,
                linearDamping=params.linear_damping,
                angularDamping=params.angular_damping,
                physicsClientId=client_id,
            )
            self.body_ids.append(body)
        self.constraint_ids: list[int] = []
        for gap, pivot, force in ((1, half, params.joint_max_force_n), (2, 2 * half, 0.0)):
            for a, b in zip(self.body_ids, self.body_ids[gap:], strict=False):
                limit = force if gap == 1 else params.bend_max_force_n
                self._link(a, b, pivot, limit)

    def _link(self, a: int, b: int, pivot: float, max_force: float) -> None:
        cid = self.client_id
        constraint = pb.createConstraint(
            a,
            -1,
            b,
            -1,
            pb.JOINT_POINT2POINT,
            [0, 0, 0],
            [pivot, 0, 0],
            [-pivot, 0, 0],
            physicsClientId=cid,
        )
        pb.changeConstraint(constraint, maxForce=max_force, physicsClientId=cid)
        pb.setCollisionFilterPair(a, b, -1, -1, 0, physicsClientId=cid)
        self.constraint_ids.append(constraint)

    def link_positions(self) -> NDArray[np.float64]:
        cid = self.client_id
        return np.array(
            [pb.getBasePositionAndOrientation(b, physicsClientId=cid)[0] for b in self.body_ids]
        )

    def link_speeds(self) -> NDArray[np.float64]:
        cid = self.client_id
        vel = [pb.getBaseVelocity(b, physicsClientId=cid)[0] for b in self.body_ids]
        return np.asarray(np.linalg.norm(np.array(vel), axis=1), dtype=np.float64)

    def stretch(self) -> float:
        """Relative length change of the chain: the gaps opened at the joints over the
        rest length (0 = every joint closed)."""
        cid = self.client_id
        half = self.params.link_length_m / 2
        tips = []
        for body in self.body_ids:
            pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
            axis = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 0]
            tips.append((np.asarray(pos) - half * axis, np.asarray(pos) + half * axis))
        gaps = [np.linalg.norm(a[1] - b[0]) for a, b in itertools.pairwise(tips)]
        return float(np.sum(gaps) / self.params.length_m)

    def remove(self) -> None:
        cid = self.client_id
        for c in self.constraint_ids:
            pb.removeConstraint(c, physicsClientId=cid)
        for b in self.body_ids:
            pb.removeBody(b, physicsClientId=cid)
        self.constraint_ids, self.body_ids = [], []


def _headings(centres: NDArray[np.float64]) -> NDArray[np.float64]:
    d = np.diff(centres[:, :2], axis=0)
    d = np.vstack([d[:1], (d[1:] + d[:-1]) / 2, d[-1:]])
    return np.arctan2(d[:, 1], d[:, 0])
