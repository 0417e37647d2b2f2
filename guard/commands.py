"""The guard's commands: `knotlog guard-study`; and `open_guard`, which the program hands
to `simulate` and `record` for `--guard`. Top-level imports stay light: the model, the
features and the simulator load when a command runs."""

from __future__ import annotations

from typing import TYPE_CHECKING

from knotlog.core.cli import Command

if TYPE_CHECKING:
    from knotlog.recorder.guard import GuardSpec
    from knotlog.recorder.guard_options import GuardRequest


def open_guard(request: GuardRequest) -> GuardSpec:
    """`knotlog.guard.opener.open_guard`, imported when `--guard` is given."""
    from knotlog.guard.opener import open_guard as impl

    return impl(request)


COMMANDS: list[Command] = []
