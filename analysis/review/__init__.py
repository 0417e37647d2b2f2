"""`knotlog review`: episodes, or the steps an SQL condition selects from the index,
streamed to rerun (saved as .rrd, served to the web viewer, or shown in the native one)."""
