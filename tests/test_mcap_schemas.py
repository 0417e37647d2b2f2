"""The schemas: generated code in step with the .proto files, and self-contained
descriptor sets (docs/log-format.md's topic table is checked in test_docs_tables.py)."""

from __future__ import annotations

import importlib.util

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from knotlog.recorder.log import messages
from knotlog.schemas import SCHEMA_VERSION, build, topics
from knotlog.schemas.descriptors import file_descriptor_set


@pytest.mark.skipif(importlib.util.find_spec("grpc_tools") is None, reason="needs grpcio-tools")
def test_generated_code_is_what_just_schemas_makes_from_the_protos() -> None:
    assert build.main(["--check"]) == 0


def test_every_proto_states_the_schema_version() -> None:
    for proto in build.proto_files():
        assert f"knotlog schema version {SCHEMA_VERSION} " in proto.read_text()
    assert build.proto_files(), "no .proto files found"


@pytest.mark.parametrize("topic", topics.TOPICS, ids=lambda t: t.name)
def test_each_schema_is_a_self_contained_descriptor_set(topic: topics.Topic) -> None:
    data = file_descriptor_set(messages.descriptor(topic))
    files = descriptor_pb2.FileDescriptorSet.FromString(data).file
    names = [f.name for f in files]
    assert len(set(names)) == len(names)
    for i, file in enumerate(files):  # dependencies first
        assert set(file.dependency) <= set(names[:i])
    pool = descriptor_pool.DescriptorPool()
    for file in files:
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(topic.schema))
    assert cls.DESCRIPTOR.full_name == topic.schema
    assert file_descriptor_set(messages.descriptor(topic)) == data  # deterministic
