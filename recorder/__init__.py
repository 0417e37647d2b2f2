"""knotlog recorder: knot-tying episodes simulated in pybullet, judged by physics."""
