"""Which episodes a recording holds, decided in seed order while workers run ahead.

`--episodes N` is the indices 0 .. N-1. `--steps N` is what `iter_episodes` would run:
the shortest prefix of indices whose episodes hold at least N steps together. Workers
finish out of order, so the scheduler may start an episode before it knows whether the
prefix needs it (speculation); it never starts one it knows is not needed, and it
settles the prefix only once every episode in it has finished.
"""

from __future__ import annotations

from collections.abc import Mapping


class Schedule:
    def __init__(
        self, *, steps: int | None, episodes: int | None, finished: Mapping[int, int] = {}
    ) -> None:
        """`finished`: index -> steps of episodes already recorded (for `--resume`)."""
        if (steps is None) == (episodes is None):
            raise ValueError("give exactly one of steps and episodes")
        self.steps, self.episodes = steps, episodes
        self.finished: dict[int, int] = dict(finished)
        self.running: dict[int, int] = {}  # index -> steps reported so far
        self._next = 0  # every index below this is finished or running

    def _known_needed(self, index: int) -> bool:
        """Whether the prefix certainly includes `index` (or cannot yet exclude it)."""
        if self.episodes is not None:
            return index < self.episodes
        assert self.steps is not None
        # Steps that the episodes before `index` hold at least (running ones may grow).
        lower = 0
        for i in range(index):
            lower += self.finished.get(i, self.running.get(i, 0))
        return lower < self.steps

    def next_index(self) -> int | None:
        """The next episode to start, or None while none may be needed."""
        while self._next in self.finished:
            self._next += 1
        if not self._known_needed(self._next):
            return None
        index = self._next
        self.running[index] = 0
        self._next += 1
        return index

    def step(self, index: int) -> None:
        self.running[index] += 1

    def finish(self, index: int, steps: int) -> None:
        self.running.pop(index, None)
        self.finished[index] = steps

    def last_index(self) -> int | None:
        """The last index of the recording once it is settled (-1: empty), else None."""
        if self.episodes is not None:
            done = all(i in self.finished for i in range(self.episodes))
            return self.episodes - 1 if done else None
        assert self.steps is not None
        total, index = 0, 0
        while total < self.steps:
            if index not in self.finished:
                return None
            total += self.finished[index]
            index += 1
        return index - 1
