"""One simulated scene: table, rope, two grippers and the overhead camera, in its own
pybullet client. A `World` is a context manager; leaving it disconnects the client."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import TracebackType

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from knotlog.recorder.geometry import Pose
from knotlog.recorder.gripper import Gripper, GripperParams
from knotlog.recorder.rope import Rope, RopeParams

TIME_STEP_NS = 4_166_667  # ~240 Hz, an integer so that log times are exact
SETTLE_SPEED_M_S = 0.005


@dataclass(frozen=True)
class PhysicsParams:
    time_step_ns: int = TIME_STEP_NS
    solver_iterations: int = 40
    table_friction: float = 0.9
    settle_timeout_s: float = 4.0


HOMES = {
    "left": Pose.top_down((-0.25, 0.55, 0.45), 0.0),
    "right": Pose.top_down((0.25, 0.55, 0.45), 0.0),
}


@dataclass
class World:
    rope_params: RopeParams = field(default_factory=RopeParams)
    gripper_params: GripperParams = field(default_factory=GripperParams)
    physics: PhysicsParams = field(default_factory=PhysicsParams)
    client_id: int = -1
    time_ns: int = 0
    rope: Rope | None = None
    grippers: dict[str, Gripper] = field(default_factory=dict)
    table_id: int = -1

    def __enter__(self) -> World:
        self.client_id = pb.connect(pb.DIRECT)
        cid = self.client_id
        pb.setGravity(0, 0, -9.81, physicsClientId=cid)
        pb.setTimeStep(self.physics.time_step_ns * 1e-9, physicsClientId=cid)
        pb.setPhysicsEngineParameter(
            numSolverIterations=self.physics.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        half = [0.7, 0.6, 0.02]
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        visual = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.35, 0.3, 0.25, 1], physicsClientId=cid
        )
        self.table_id = pb.createMultiBody(
            0, shape, visual, basePosition=[0, 0, -half[2]], physicsClientId=cid
        )
        pb.changeDynamics(
            self.table_id, -1, lateralFriction=self.physics.table_friction, physicsClientId=cid
        )
        for name, home in HOMES.items():
            gripper = Gripper(cid, name, home, self.gripper_params)
            gripper.ignore_collisions_with(self.table_id)
            self.grippers[name] = gripper
        left, right = self.grippers["left"], self.grippers["right"]
        left.ignore_collisions_with(right.body_id)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.client_id >= 0:
            pb.disconnect(physicsClientId=self.client_id)
            self.client_id = -1

    def place_rope(self, centres: NDArray[np.float64]) -> Rope:
        if self.rope is not None:
            self.rope.remove()
        self.rope = Rope(self.client_id, self.rope_params, centres)
        return self.rope

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client_id)
            self.time_ns += self.physics.time_step_ns

    def coast(self) -> None:
        """Advance the clock one tick without physics, for while nothing touches a rope
        at rest (see `executor`): it would only lie there."""
        self.time_ns += self.physics.time_step_ns

    def settle(self) -> bool:
        """Step until every rope link moves slower than 5 mm/s; False on time-out."""
        assert self.rope is not None
        limit = self.time_ns + int(self.physics.settle_timeout_s * 1e9)
        self.step(24)
        while self.time_ns < limit:
            if float(np.max(self.rope.link_speeds())) < SETTLE_SPEED_M_S:
                return True
            self.step(12)
        return False

    def body_count(self) -> int:
        return int(pb.getNumBodies(physicsClientId=self.client_id))
