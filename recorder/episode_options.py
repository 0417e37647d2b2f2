"""The options that choose episodes and their settings, shared by `simulate` and `record`."""

from __future__ import annotations

import argparse
from dataclasses import replace

from knotlog.core.cli import non_negative_float, non_negative_int, positive_int, unit_float
from knotlog.recorder.settings import EpisodeSettings

DEFAULT_STEPS = 300


def add_episode_arguments(
    parser: argparse.ArgumentParser, *, episodes_help: str | None = None
) -> None:
    """The options that choose episodes and their settings (`simulate`, `record`); with
    `episodes_help`, only `--episodes` chooses how many (`guard-study`)."""
    default = EpisodeSettings()
    if episodes_help is not None:
        parser.add_argument("--episodes", type=positive_int, metavar="N", help=episodes_help)
    else:
        amount = parser.add_mutually_exclusive_group()
        amount.add_argument(
            "--steps",
            type=positive_int,
            metavar="N",
            help=f"run whole episodes until at least N steps (default: {DEFAULT_STEPS})",
        )
        amount.add_argument(
            "--episodes", type=positive_int, metavar="N", help="run exactly N episodes"
        )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, metavar="S", help="base seed (default: 0)"
    )
    parser.add_argument(
        "--noise",
        type=unit_float,
        metavar="X",
        help="execution variation in [0, 1]; 0 runs the nominal plans "
        f"(default: {default.noise:g})",
    )
    parser.add_argument(
        "--depth-noise",
        type=non_negative_float,
        metavar="M",
        help="depth noise std in metres at 1 m range, growing with depth squared "
        f"(default: {default.depth_noise_m:g})",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        metavar="N",
        help=f"end each episode after N steps (default: {default.max_steps})",
    )


def episode_settings(args: argparse.Namespace) -> EpisodeSettings:
    """`EpisodeSettings` with the options of `add_episode_arguments` applied."""
    settings = EpisodeSettings()
    if args.noise is not None:
        settings = replace(settings, noise=args.noise)
    if args.depth_noise is not None:
        settings = replace(settings, depth_noise_m=args.depth_noise)
    if args.max_steps is not None:
        settings = replace(settings, max_steps=args.max_steps)
    return settings


def step_target(args: argparse.Namespace) -> int | None:
    """--steps, or the default when neither --steps nor --episodes was given."""
    steps: int | None = args.steps
    return DEFAULT_STEPS if steps is None and args.episodes is None else steps
