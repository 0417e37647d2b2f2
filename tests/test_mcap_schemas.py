"""The schemas: generated code in step with the .proto files, self-contained descriptor
sets, and one list of topics and metadata keys that the README documents."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from recorder.log import messages, topics
from schemas import SCHEMA_VERSION, build
from schemas.descriptors import file_descriptor_set

REPO = Path(__file__).resolve().parents[1]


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


def test_the_readme_documents_every_topic_as_the_constants_module_says() -> None:
    readme = (REPO / "README.md").read_text()
    rows = {}
    for line in readme.splitlines():
        match = re.match(r"\| `(/[^`]+)` \| `([^`]+)` \| ([^|]+) \| ([^|]+) \|", line)
        if match:
            rows[match[1]] = (match[2], match[3].strip(), match[4].strip())
    for topic in topics.TOPICS:
        assert topic.name in rows, f"README lacks {topic.name}"
        schema, rate, frame = rows[topic.name]
        assert schema == topic.schema
        assert rate.startswith(topic.rate), (topic.name, rate)
        assert frame == f"`{topic.frame}`" if topic.frame != "-" else frame == "-"
    assert set(rows) == {t.name for t in topics.TOPICS}


def test_the_readme_names_every_metadata_key_the_constants_module_lists() -> None:
    readme = (REPO / "README.md").read_text()
    paragraph = readme[readme.index("**Metadata.**") :].split("\n\n")[0]
    named = set(re.findall(r"`([a-z_]+)`", paragraph))
    missing = [key for key in topics.METADATA_KEYS if key not in named]
    assert not missing, f"README's metadata paragraph lacks {missing}"
