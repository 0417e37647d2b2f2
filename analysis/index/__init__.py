"""The episode index: MCAP episode files scanned into DuckDB tables (`knotlog index`)."""
