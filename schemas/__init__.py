"""knotlog message definitions: the single source of truth for what a log contains."""
