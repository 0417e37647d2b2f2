"""A parallel-jaw gripper driven along a 6-DoF pose trajectory.

The gripper's frame is its tool centre point (between the fingertips): z is the approach
direction, y the jaw axis. A grasp is physical in the way Berkeley's rope simulator made
it: closing the jaws attaches every rope link that lies between the fingers, with a
force-limited joint; when the pull exceeds that limit the link falls behind and slips out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from knotlog.recorder.geometry import Pose

FINGER_HALF = (0.008, 0.004, 0.02)  # x (width), y (thickness), z (length)
FINGER_CENTRE_Z = -0.016  # fingertips end 4 mm past the tool centre point
PALM_HALF = (0.012, 0.035, 0.008)
PALM_CENTRE_Z = -0.044


@dataclass(frozen=True)
class GripperParams:
    max_aperture_m: float = 0.05
    mass_kg: float = 0.5
    drive_force_n: float = 300.0
    finger_force_n: float = 20.0
    grasp_force_n: float = 3.0  # per held link: past this pull the link slips
    slip_distance_m: float = 0.012


@dataclass
class _Hold:
    link_index: int
    body_id: int
    constraint_id: int
    pivot_in_tool: NDArray[np.float64]


@dataclass
class Gripper:
    """One gripper body in one pybullet world."""

    client_id: int
    name: str
    home: Pose
    params: GripperParams = field(default_factory=GripperParams)
    body_id: int = -1
    drive_id: int = -1
    closed: bool = False
    holds: list[_Hold] = field(default_factory=list)

    def __post_init__(self) -> None:
        cid = self.client_id
        colour = [0.2, 0.35, 0.8, 1.0] if self.name == "left" else [0.8, 0.25, 0.25, 1.0]
        palm_c = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=PALM_HALF, physicsClientId=cid)
        palm_v = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=PALM_HALF, rgbaColor=colour, physicsClientId=cid
        )
        fing_c = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=FINGER_HALF, physicsClientId=cid)
        fing_v = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=FINGER_HALF, rgbaColor=colour, physicsClientId=cid
        )
        # The base carries no shape at the tool point; the palm is a fixed link above it.
        self.body_id = pb.createMultiBody(
            baseMass=self.params.mass_kg,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=-1,
            basePosition=self.home.position,
            baseOrientation=self.home.orientation,
            linkMasses=[0.1, 0.05, 0.05],
            linkCollisionShapeIndices=[palm_c, fing_c, fing_c],
            linkVisualShapeIndices=[palm_v, fing_v, fing_v],
            linkPositions=[
                [0, 0, PALM_CENTRE_Z],
                [0, FINGER_HALF[1], FINGER_CENTRE_Z],
                [0, -FINGER_HALF[1], FINGER_CENTRE_Z],
            ],
            linkOrientations=[[0, 0, 0, 1]] * 3,
            linkInertialFramePositions=[[0, 0, 0]] * 3,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 3,
            linkParentIndices=[0, 0, 0],
            linkJointTypes=[pb.JOINT_FIXED, pb.JOINT_PRISMATIC, pb.JOINT_PRISMATIC],
            linkJointAxis=[[0, 0, 1], [0, 1, 0], [0, -1, 0]],
            physicsClientId=cid,
        )
        for finger in (1, 2):
            pb.changeDynamics(
                self.body_id,
                finger,
                lateralFriction=0.5,
                jointLowerLimit=0.0,
                jointUpperLimit=self.params.max_aperture_m / 2,
                physicsClientId=cid,
            )
        self.drive_id = pb.createConstraint(
            self.body_id,
            -1,
            -1,
            -1,
            pb.JOINT_FIXED,
            [0, 0, 0],
            [0, 0, 0],
            self.home.position,
            childFrameOrientation=self.home.orientation,
            physicsClientId=cid,
        )
        pb.changeConstraint(self.drive_id, maxForce=self.params.drive_force_n, physicsClientId=cid)
        self._set_fingers(self.params.max_aperture_m / 2)

    def ignore_collisions_with(self, body_id: int) -> None:
        for link in (-1, 0, 1, 2):
            pb.setCollisionFilterPair(
                self.body_id, body_id, link, -1, 0, physicsClientId=self.client_id
            )

    def drive_to(self, position: NDArray[np.float64], quat: NDArray[np.float64]) -> None:
        """Move the drive constraint's target: the executor calls it every tick."""
        pb.changeConstraint(
            self.drive_id,
            jointChildPivot=position.tolist(),
            jointChildFrameOrientation=quat.tolist(),
            maxForce=self.params.drive_force_n,
            physicsClientId=self.client_id,
        )

    def place_at(self, position: NDArray[np.float64], quat: NDArray[np.float64]) -> None:
        """Put the gripper at rest on this pose (and its drive's target there) without
        simulating the way: for motions far from the rope."""
        cid = self.client_id
        pb.resetBasePositionAndOrientation(
            self.body_id, position.tolist(), quat.tolist(), physicsClientId=cid
        )
        pb.resetBaseVelocity(self.body_id, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        self.drive_to(position, quat)

    def pose(self) -> Pose:
        pos, orn = pb.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client_id)
        return Pose((pos[0], pos[1], pos[2]), (orn[0], orn[1], orn[2], orn[3]))

    def aperture_m(self) -> float:
        states = pb.getJointStates(self.body_id, [1, 2], physicsClientId=self.client_id)
        return float(states[0][0] + states[1][0])

    @property
    def held_links(self) -> tuple[int, ...]:
        return tuple(h.link_index for h in self.holds)

    def close(self, link_body_ids: list[int], link_radius_m: float) -> tuple[int, ...]:
        """Close the jaws; hold every link whose centre lies between the fingers."""
        self.closed = True
        tool = self.pose()
        world_to_tool = tool.inverse()
        half_gap = self.aperture_m() / 2
        cid = self.client_id
        for index, body in enumerate(link_body_ids):
            centre = pb.getBasePositionAndOrientation(body, physicsClientId=cid)[0]
            local = world_to_tool.transform_points(np.asarray([centre]))[0]
            between = (
                abs(local[0]) <= FINGER_HALF[0] + link_radius_m
                and abs(local[1]) <= half_gap
                and -0.03 <= local[2] <= 0.004 + link_radius_m
            )
            if not between:
                continue
            constraint = pb.createConstraint(
                self.body_id,
                -1,
                body,
                -1,
                pb.JOINT_POINT2POINT,
                [0, 0, 0],
                local.tolist(),
                [0, 0, 0],
                physicsClientId=cid,
            )
            pb.changeConstraint(constraint, maxForce=self.params.grasp_force_n, physicsClientId=cid)
            for finger in (1, 2):
                pb.setCollisionFilterPair(self.body_id, body, finger, -1, 0, physicsClientId=cid)
            self.holds.append(_Hold(index, body, constraint, local))
        self._set_fingers(link_radius_m if self.holds else 0.0)
        return self.held_links

    def open(self) -> None:
        self.closed = False
        for hold in list(self.holds):
            self._release(hold)
        self._set_fingers(self.params.max_aperture_m / 2)

    def set_opening(self, aperture_m: float | None) -> None:
        """Open the jaws only this wide (None: the widest) before a grasp, so that closing
        holds only what lies this close to the tool point."""
        widest = self.params.max_aperture_m
        self._set_fingers(min(widest, aperture_m if aperture_m is not None else widest) / 2)

    def check_slip(self) -> tuple[int, ...]:
        """Release links pulled out of the jaws; returns the links that slipped."""
        if not self.holds:
            return ()
        cid = self.client_id
        pos, orn = pb.getBasePositionAndOrientation(self.body_id, physicsClientId=cid)
        rot = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        slipped = []
        for hold in list(self.holds):
            anchor = rot @ hold.pivot_in_tool + np.asarray(pos)
            centre = pb.getBasePositionAndOrientation(hold.body_id, physicsClientId=cid)[0]
            if np.linalg.norm(np.asarray(centre) - anchor) > self.params.slip_distance_m:
                self._release(hold)
                slipped.append(hold.link_index)
        return tuple(slipped)

    def _release(self, hold: _Hold) -> None:
        cid = self.client_id
        pb.removeConstraint(hold.constraint_id, physicsClientId=cid)
        for finger in (1, 2):
            pb.setCollisionFilterPair(
                self.body_id, hold.body_id, finger, -1, 1, physicsClientId=cid
            )
        self.holds.remove(hold)

    def _set_fingers(self, half_opening_m: float) -> None:
        for finger in (1, 2):
            pb.setJointMotorControl2(
                self.body_id,
                finger,
                pb.POSITION_CONTROL,
                targetPosition=half_opening_m,
                force=self.params.finger_force_n,
                maxVelocity=0.2,
                physicsClientId=self.client_id,
            )

    def remove(self) -> None:
        self.open()
        pb.removeConstraint(self.drive_id, physicsClientId=self.client_id)
        pb.removeBody(self.body_id, physicsClientId=self.client_id)
