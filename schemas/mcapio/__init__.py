"""The MCAP layer under `knotlog.schemas.episode_file`: just enough MCAP to read an episode
file fast (`file`, `spans`), chunks decompressed within a budget (`inflate`), and why a
file cannot be read (`damage`)."""
