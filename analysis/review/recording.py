"""An episode, or some of its steps, logged to a rerun recording passed in explicitly.

Every temporal row goes through `send_columns` (`columns.Sender`), on two timelines:
`sim_time` and `step`. Nothing is logged with `log()` but static styling, so no
`log_time`/`log_tick` timeline is added and the same input gives the same data.

Entities, under a root ("" for a whole episode, `/steps/ep<key>_s<step>` for a replayed
step): `world/rope/links` (Points3D), `world/rope/centreline` (LineStrips3D),
`world/scene` (Points3D), `world/camera` (Transform3D + Pinhole), `world/grippers/<g>`
(Transform3D) with `world/grippers/<g>/jaws` (Boxes3D: palm and fingers, green open, red
closed), `world/trajectories/<g>` (LineStrips3D of the step's path, thick where closed) and
`log` (TextLog, one entry per step); `/step` (TextDocument) is the current step's card.
The scene cloud is coloured by height (`palette`). The per-step strip, the confidence
plot and, in a guarded episode, the guard's plot are `/verdicts/...`, `/confidence/...`
and `/guard/...` (`verdicts`), outside the root, so a replayed step's points stay when its
root is cleared.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from knotlog.analysis.review import grippers, guarded, palette, texts, verdicts
from knotlog.analysis.review.columns import Sender, within
from knotlog.analysis.review.episode import Episode
from knotlog.schemas.episode_columns import GRIPPERS
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

CARD_PATH = "/step"
ROPE_COLOUR = (235, 170, 40)
SCENE_RADIUS_M = 0.0015


@dataclass(frozen=True)
class Placement:
    root: str = ""  # entity path prefix
    shift_ns: int = 0  # added to every log time on sim_time
    sequence: int | None = None  # the `step` timeline's value; None: each step's index
    clear_at_end: bool = False  # clear the root once the (last) step has played


def log_episode(
    rec: rr.RecordingStream, episode: Episode, *, key: int, predictions: texts.Predictions | None
) -> None:
    """The whole episode at its own times; the `step` timeline is the step index."""
    verdicts.log_styles(rec, [(key, s) for s in episode.steps], predictions)
    _log(rec, episode, episode.steps, key=key, predictions=predictions, place=Placement())


def log_step(
    rec: rr.RecordingStream,
    episode: Episode,
    step: StepResult,
    *,
    key: int,
    predictions: texts.Predictions | None,
    at_ns: int,
    sequence: int,
) -> int:
    """One step under `/steps/ep<key>_s<step>`, played from `at_ns` on sim_time and
    cleared when it ends; returns that end. The strip's styles are the caller's to log,
    once for all the steps (`verdicts.log_styles`)."""
    root = f"/steps/ep{key}_s{step.index}"
    placement = Placement(root, at_ns - step.start_time_ns, sequence, clear_at_end=True)
    _log(rec, episode, [step], key=key, predictions=predictions, place=placement)
    return at_ns + step.end_time_ns - step.start_time_ns


def _log(
    rec: rr.RecordingStream,
    episode: Episode,
    steps: Sequence[StepResult],
    *,
    key: int,
    predictions: texts.Predictions | None,
    place: Placement,
) -> None:
    world = f"{place.root}/world"
    send = Sender(rec, steps, shift_ns=place.shift_ns, sequence=place.sequence)
    _static(rec, world)
    starts = np.array([s.start_time_ns for s in steps], np.int64)
    first = np.arange(len(steps))
    lines = [texts.line(key, s, texts.lookup(predictions, key, s.index)) for s in steps]
    levels = [texts.level(s, texts.lookup(predictions, key, s.index)) for s in steps]
    send(f"{place.root}/log", starts, first, rr.TextLog.columns(text=lines, level=levels))
    guard_model = guarded.describe(episode.guard)
    cards = [
        texts.card(
            key, episode.seed, s, texts.lookup(predictions, key, s.index), guard_model=guard_model
        )
        for s in steps
    ]
    send(
        CARD_PATH,
        starts,
        first,
        rr.TextDocument.columns(text=cards, media_type=["text/markdown"] * len(steps)),
    )
    verdicts.log_verdicts(steps, key=key, predictions=predictions, send=send)
    _camera(episode, starts, first, world, send)

    _rope(episode, steps, world, send)
    clouds = [
        (k, episode.clouds[s.index]) for k, s in enumerate(steps) if s.index in episode.clouds
    ]
    if clouds:
        positions = np.concatenate([c for _, (_, c) in clouds])
        column = rr.Points3D.columns(positions=positions, colors=palette.height_colours(positions))
        send(
            f"{world}/scene",
            np.array([t for _, (t, _) in clouds], np.int64),
            np.array([k for k, _ in clouds], np.int64),
            column.partition([len(c) for _, (_, c) in clouds]),
        )
    for gripper in GRIPPERS:
        grippers.log_gripper(
            episode,
            steps,
            gripper=gripper,
            path=f"{world}/grippers/{gripper}",
            trajectory_path=f"{world}/trajectories/{gripper}",
            send=send,
        )
    if place.clear_at_end:
        end = np.array([steps[-1].end_time_ns], np.int64)
        send(place.root, end, np.array([len(steps) - 1]), rr.Clear.columns(is_recursive=[True]))


def _static(rec: rr.RecordingStream, world: str) -> None:
    """What does not change: sizes and colours (static, so logged once, with no time)."""
    rec.log(
        f"{world}/rope/links", rr.Points3D.from_fields(radii=0.005, colors=ROPE_COLOUR), static=True
    )
    rec.log(
        f"{world}/rope/centreline",
        rr.LineStrips3D.from_fields(radii=0.002, colors=ROPE_COLOUR),
        static=True,
    )
    # No static colour for the cloud: a static one would override each point's height colour.
    rec.log(f"{world}/scene", rr.Points3D.from_fields(radii=SCENE_RADIUS_M), static=True)
    for gripper in GRIPPERS:
        grippers.log_static(rec, f"{world}/grippers/{gripper}")


def _camera(
    episode: Episode, times: NDArray[np.int64], which: NDArray[np.int64], world: str, send: Sender
) -> None:
    """The overhead camera's pose and intrinsics (from the `episode` metadata), per step."""
    pose, intrinsics = episode.camera.get("camera_pose"), episode.camera.get("camera_intrinsics")
    if not isinstance(pose, dict) or not isinstance(intrinsics, dict):
        return
    n = len(times)
    translation = np.tile(np.asarray(pose["position"], np.float64), (n, 1))
    quaternion = np.tile(np.asarray(pose["orientation_xyzw"], np.float64), (n, 1))
    send(
        f"{world}/camera",
        times,
        which,
        rr.Transform3D.columns(translation=translation, quaternion=quaternion),
    )
    k = np.asarray(intrinsics["K"], np.float64).reshape(3, 3)
    pinhole = rr.Pinhole.columns(
        image_from_camera=np.tile(k, (n, 1, 1)),
        resolution=np.tile([intrinsics["width"], intrinsics["height"]], (n, 1)),
        image_plane_distance=np.full(n, 0.15),
    )
    send(f"{world}/camera", times, which, pinhole)


def _rope(episode: Episode, steps: Sequence[StepResult], world: str, send: Sender) -> None:
    """The link centres as points and as the rope's centreline, one row per sample."""
    which = within(episode, steps, episode.rope_times)
    keep = np.flatnonzero(which >= 0)
    if not len(keep):
        return
    rope, times = episode.rope[keep], episode.rope_times[keep]
    points = rr.Points3D.columns(positions=rope.reshape(-1, 3))
    send(f"{world}/rope/links", times, which[keep], points.partition([rope.shape[1]] * len(keep)))
    strips = rr.LineStrips3D.columns(strips=list(rope))
    send(f"{world}/rope/centreline", times, which[keep], strips)
