"""Episode logs: MCAP files with protobuf messages, one file per episode.

`topics` names what a log holds, `messages` builds the protobuf messages, `writer` and
`reader` write and read one episode file, `recording` records one episode to its file;
`schedule` decides which episodes a recording holds, `workers` runs the worker processes,
`dataset` keeps the output folder, and `commands` is what `knotlog record` and
`knotlog info` do.
"""
