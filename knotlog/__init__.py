"""knotlog: data logging and offline analysis for learning rope manipulation primitives.

The import package of the whole project: `knotlog.schemas` (the log contract),
`knotlog.core`, `knotlog.recorder`, `knotlog.analysis`, and `knotlog.cli` (the program)
on top; ARCHITECTURE.md draws the layers. The subpackages live in the repository's
top-level folders of the same names (linked here), so the layout shows the layers.
"""

__version__ = "0.1.0"
