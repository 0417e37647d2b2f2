"""A recorded episode file, read back with nothing but the plain `mcap` reader and
protobuf classes rebuilt from the schema bytes stored in the file: no knotlog code is
imported here, so this is what any other tool sees. Every topic is checked."""

from __future__ import annotations

import json
import math
import platform
from collections import defaultdict
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from statistics import median
from typing import Any

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import NonSeekingReader, make_reader

Decoded = dict[str, list[tuple[int, Any]]]  # topic -> [(log time ns, message)]

EXPECTED_TOPICS = {
    "/episode": "knotlog.EpisodeInfo",
    "/step/result": "knotlog.StepResult",
    "/step/plan": "knotlog.StepPlan",
    "/camera/points": "foxglove.PointCloud",
    "/camera/calibration": "foxglove.CameraCalibration",
    "/tf/camera": "foxglove.FrameTransform",
    "/tf/grippers": "foxglove.FrameTransforms",
    "/gripper/left/state": "knotlog.GripperState",
    "/gripper/right/state": "knotlog.GripperState",
    "/rope/links": "foxglove.PointCloud",
    "/camera/color": "foxglove.RawImage",
    "/camera/depth": "foxglove.RawImage",
}
FLOAT32, FLOAT64 = 7, 8  # foxglove.PackedElementField.NumericType


def message_class(schema_name: str, schema_data: bytes) -> Callable[[bytes], Any]:
    """A message class built in a fresh pool from the file's FileDescriptorSet alone."""
    files = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:  # dependencies come first
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))
    return cls.FromString


@pytest.fixture(scope="module")
def episode(recorded_one_worker: Path) -> tuple[Path, Any, dict[str, str], Decoded]:
    path = recorded_one_worker / "episode-0.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        decoders: dict[int, Callable[[bytes], Any]] = {}
        decoded: Decoded = defaultdict(list)
        for schema, channel, message in reader.iter_messages():
            assert schema is not None
            if channel.id not in decoders:
                decoders[channel.id] = message_class(schema.name, schema.data)
            decoded[channel.topic].append((message.log_time, decoders[channel.id](message.data)))
    with open(path, "rb") as f:  # the data section's CRC and every chunk's, read linearly
        for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
            pass
    return path, summary, metadata["episode"], decoded


def stamp_ns(timestamp: Any) -> int:
    return int(timestamp.seconds) * 1_000_000_000 + int(timestamp.nanos)


def test_every_channel_is_protobuf_with_its_schema_in_the_file(episode: Any) -> None:
    _, summary, _, _ = episode
    topics = {}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf"
        topics[channel.topic] = schema.name
        names = [f.name for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file]
        if schema.name.startswith("foxglove.") or schema.name == "knotlog.GripperState":
            assert "google/protobuf/timestamp.proto" in names
    assert topics == EXPECTED_TOPICS


def test_the_file_is_chunked_with_zstd_crcs_and_a_chunk_per_step(episode: Any) -> None:
    _, summary, _, decoded = episode
    steps = len(decoded["/step/result"])
    assert steps >= 1
    chunks = summary.chunk_indexes
    assert len(chunks) >= steps + 1  # flushed after every step, then the episode info
    assert {c.compression for c in chunks} == {"zstd"}
    assert all(c.message_index_length > 0 for c in chunks)
    stats = summary.statistics
    counts = {summary.channels[i].topic: n for i, n in stats.channel_message_counts.items()}
    assert counts == {topic: len(decoded[topic]) for topic in EXPECTED_TOPICS}


def test_the_episode_metadata_holds_seed_versions_and_parameters(episode: Any) -> None:
    _, _, meta, _ = episode
    assert meta["seed"] == "0" and meta["base_seed"] == "0" and meta["index"] == "0"
    assert meta["schema_version"] == "1" and meta["software_version"]
    assert meta["simulator"].startswith("pybullet ") and meta["images"] == "true"
    settings = json.loads(meta["episode_settings"])
    assert settings["max_steps"] == 2 and 0 <= settings["noise"] <= 1
    assert json.loads(meta["rope_params"])["n_links"] == 40
    assert json.loads(meta["physics_params"])["time_step_ns"] == 4_166_667
    assert "grasp_force_n" in json.loads(meta["gripper_params"])
    intrinsics = json.loads(meta["camera_intrinsics"])
    assert (intrinsics["width"], intrinsics["height"]) == (640, 480)
    assert len(intrinsics["K"]) == 9 and len(intrinsics["P"]) == 12
    assert json.loads(meta["camera_pose"])["position"] == [0.0, 0.0, 1.0]


def test_the_episode_metadata_records_the_platform_it_was_recorded_on(episode: Any) -> None:
    """Versions as the installed distributions state them, and numpy's SIMD as this
    process runs it (the recording ran in the same environment)."""
    _, _, meta, _ = episode
    recorded = json.loads(meta["platform"])
    for name in ("numpy", "scipy", "open3d", "pybullet"):
        assert recorded[name] == metadata.version(name)
    assert recorded["python"] == platform.python_version()
    assert recorded["machine"] == platform.machine()
    umath = np._core._multiarray_umath
    assert recorded["simd"]["baseline"] == list(umath.__cpu_baseline__)
    enabled = [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__[f]]
    assert recorded["simd"]["dispatched"] == enabled
    assert recorded["blas"] and all(lib["library"] and lib["kernels"] for lib in recorded["blas"])


def test_step_results_tile_the_episode_in_simulation_time(episode: Any) -> None:
    _, _, _, decoded = episode
    results = decoded["/step/result"]
    assert [m.index for _, m in results] == list(range(len(results)))
    for (log_time, m), (_, after) in zip(results, [*results[1:], (0, None)], strict=True):
        assert log_time == m.end_time_ns > m.start_time_ns > 0
        assert m.episode_seed == 0 and m.attempted and m.reason
        assert m.label in (m.attempted, "failure")
        assert (m.reason == "ok") == (m.label == m.attempted)
        if after is not None:
            assert after.start_time_ns == m.end_time_ns
    ((log_time, info),) = decoded["/episode"]
    assert log_time == results[-1][1].end_time_ns == info.end_time_ns
    assert info.steps == len(results) and info.images and info.schema_version == 1
    assert list(info.labels) == [m.label for _, m in results]
    assert info.overhand == results[-1][1].overhand


def steps_of(decoded: Decoded) -> list[tuple[int, int]]:
    return [(m.start_time_ns, m.end_time_ns) for _, m in decoded["/step/result"]]


@pytest.mark.parametrize("topic", ["/camera/points", "/camera/calibration", "/tf/camera"])
def test_per_step_data_is_logged_once_at_the_step_start(episode: Any, topic: str) -> None:
    _, _, _, decoded = episode
    assert [t for t, _ in decoded[topic]] == [start for start, _ in steps_of(decoded)]
    assert all(stamp_ns(m.timestamp) == t for t, m in decoded[topic])


def test_the_scene_cloud_is_float32_xyz_in_world_on_the_table(episode: Any) -> None:
    _, _, _, decoded = episode
    for _, cloud in decoded["/camera/points"]:
        assert cloud.frame_id == "world" and cloud.point_stride == 12
        fields = [(f.name, f.offset, f.type) for f in cloud.fields]
        assert fields == [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32)]
        points = np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 3)
        assert len(points) > 100
        assert np.all(np.abs(points[:, 0]) <= 0.5) and np.all(np.abs(points[:, 1]) <= 0.4)
        assert np.all(points[:, 2] > 0.0) and np.all(points[:, 2] < 0.3)
        assert cloud.pose.orientation.w == 1.0


def test_the_camera_transform_and_calibration_match_the_metadata(episode: Any) -> None:
    _, _, meta, decoded = episode
    intrinsics = json.loads(meta["camera_intrinsics"])
    for _, tf in decoded["/tf/camera"]:
        assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "camera")
        assert (tf.translation.x, tf.translation.y, tf.translation.z) == (0.0, 0.0, 1.0)
        assert (tf.rotation.x, tf.rotation.w) == (1.0, 0.0)
    for _, calibration in decoded["/camera/calibration"]:
        assert calibration.frame_id == "camera"
        assert (calibration.width, calibration.height) == (640, 480)
        assert list(calibration.K) == intrinsics["K"] and list(calibration.P) == intrinsics["P"]
        assert calibration.distortion_model == "plumb_bob" and list(calibration.D) == [0.0] * 5


def test_gripper_transforms_and_states_come_at_60_hz_during_each_step(episode: Any) -> None:
    _, _, _, decoded = episode
    transforms = decoded["/tf/grippers"]
    times = [t for t, _ in transforms]
    assert median(np.diff(times)) == pytest.approx(1e9 / 60, rel=0.01)  # >= 30 Hz
    for t, message in transforms:
        frames = [(tf.parent_frame_id, tf.child_frame_id) for tf in message.transforms]
        assert frames == [("world", "gripper_left"), ("world", "gripper_right")]
        for tf in message.transforms:
            q = tf.rotation
            assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, rel_tol=1e-6)
            assert stamp_ns(tf.timestamp) == t
    for side in ("left", "right"):
        states = decoded[f"/gripper/{side}/state"]
        assert [t for t, _ in states] == times
        for t, state in states:
            assert state.gripper == side and stamp_ns(state.timestamp) == t
            assert 0.0 <= state.aperture_m <= 0.051
            assert all(0 <= link < 40 for link in state.held_links)
            assert state.closed or not state.held_links
    closed = [s for _, s in decoded["/gripper/right/state"] if s.closed]
    assert closed, "the right gripper closes at least once"
    for start, end in steps_of(decoded):
        assert any(start <= t <= end for t in times)
    assert times[0] == steps_of(decoded)[0][0]


def test_rope_link_centres_come_at_20_hz_as_float64_points(episode: Any) -> None:
    _, _, _, decoded = episode
    clouds = decoded["/rope/links"]
    times = [t for t, _ in clouds]
    assert median(np.diff(times)) == pytest.approx(1e9 / 20, rel=0.01)  # >= 10 Hz
    for t, cloud in clouds:
        assert cloud.frame_id == "world" and cloud.point_stride == 24
        assert [(f.name, f.offset, f.type) for f in cloud.fields] == [
            ("x", 0, FLOAT64),
            ("y", 8, FLOAT64),
            ("z", 16, FLOAT64),
        ]
        links = np.frombuffer(cloud.data, dtype="<f8").reshape(-1, 3)
        assert links.shape == (40, 3) and stamp_ns(cloud.timestamp) == t
        spacing = np.linalg.norm(np.diff(links, axis=0), axis=1)
        assert np.mean(spacing) == pytest.approx(0.02, rel=0.15)  # a chain of 2 cm links
        assert np.all(spacing < 0.03)  # a connected chain, in simulator order


def test_images_are_rgb8_and_metric_float_depth(episode: Any) -> None:
    _, _, _, decoded = episode
    starts = [start for start, _ in steps_of(decoded)]
    colour, depth = decoded["/camera/color"], decoded["/camera/depth"]
    assert [t for t, _ in colour] == [t for t, _ in depth] == starts
    for (_, rgb), (_, d) in zip(colour, depth, strict=True):
        assert (rgb.encoding, rgb.width, rgb.height, rgb.step) == ("rgb8", 640, 480, 1920)
        assert len(rgb.data) == 640 * 480 * 3 and rgb.frame_id == "camera"
        assert (d.encoding, d.step, d.frame_id) == ("32FC1", 2560, "camera")
        metres = np.frombuffer(d.data, dtype="<f4").reshape(480, 640)
        centre = metres[200:280, 280:360]
        assert np.nanmedian(centre) == pytest.approx(1.0, abs=0.05)  # the table, 1 m below


def test_every_message_lies_within_its_step(episode: Any) -> None:
    _, _, _, decoded = episode
    spans = steps_of(decoded)
    for topic, items in decoded.items():
        for t, _ in items:
            assert any(start <= t <= end for start, end in spans), (topic, t)
