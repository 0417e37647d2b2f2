"""knotlog core: what every layer above the log contract may use.

Errors a user sees as one line, safe terminal output, atomic output files, progress bars
and the command-line scaffolding. Nothing here knows about rope, episodes or SVMs, and
nothing here imports `knotlog.recorder` or `knotlog.analysis` (see ARCHITECTURE.md).
"""
