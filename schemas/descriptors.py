"""Self-describing schemas: a message type as a serialized `FileDescriptorSet`.

An MCAP channel with schema encoding `protobuf` stores, as its schema data, the
`FileDescriptorSet` of the file defining the message and of every file it imports,
dependencies first, so that a reader can rebuild the message class from the file alone.
"""

from __future__ import annotations

from google.protobuf import descriptor_pb2
from google.protobuf.descriptor import Descriptor, FileDescriptor


def file_descriptor_set(message: Descriptor) -> bytes:
    """The serialized `FileDescriptorSet` of `message`'s file and its transitive imports."""
    ordered: list[FileDescriptor] = []
    seen: set[str] = set()

    def visit(file: FileDescriptor) -> None:
        if file.name in seen:
            return
        seen.add(file.name)
        for dependency in file.dependencies:
            visit(dependency)
        ordered.append(file)

    visit(message.file)
    descriptor_set = descriptor_pb2.FileDescriptorSet()
    for file in ordered:
        file.CopyToProto(descriptor_set.file.add())
    return descriptor_set.SerializeToString(deterministic=True)
