"""What a file cut short lost, in one line: the warning `review` and `predict` give when
they read an episode only up to its last complete step."""

from __future__ import annotations


def loss(
    name: str,
    *,
    n_steps: int,
    last_step: int,
    last_end_ns: int,
    recorded_steps: int | None,
    using: str,
    dropped: int = 0,
) -> str:
    """The warning for the file `name`, of which `n_steps` complete steps (the last one
    `last_step`, ending at `last_end_ns`) are read and `using` ("showing", "classifying");
    `recorded_steps` is the step count of its episode info (None without one: the file
    was cut before its end), `dropped` the samples of the step in progress left out."""
    noun = "step" if n_steps == 1 else "steps"
    if recorded_steps == n_steps:
        return f"{name}: cut short after its last step (summary lost); {using} all {n_steps} {noun}"
    lost = f"; dropped {dropped} samples of the step in progress" if dropped else ""
    return (
        f"{name}: truncated after step {last_step} (no MCAP footer); {using} {n_steps} "
        f"complete {noun}, lost everything after {last_end_ns * 1e-9:.3f} s of simulation "
        f"time{lost}"
    )
