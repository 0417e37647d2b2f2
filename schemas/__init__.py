"""knotlog message definitions: the single source of truth for what a log contains.

knotlog's own messages are defined once, in `schemas/knotlog/*.proto` (package
`knotlog`); `schemas/generated/` is protoc's output for them (`just schemas`). Standard
data uses Foxglove's protobuf schemas (the `foxglove-schemas-protobuf` package).
`SCHEMA_VERSION` counts incompatible changes to knotlog's messages or to which topics
a log holds; adding a field keeps it.
"""

from __future__ import annotations

SCHEMA_VERSION = 1
