"""knotlog recorder: knot-tying episodes simulated in pybullet, judged by physics."""

__version__ = "0.1.0"
