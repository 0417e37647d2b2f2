"""knotlog analysis: index, features, cross-validated SVMs and review."""
