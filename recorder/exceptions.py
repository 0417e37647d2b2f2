"""The recorder's errors; each builds its one-line message from its fields."""

from __future__ import annotations

from knotlog.core.errors import KnotlogError


class InvalidSettingError(KnotlogError):
    def __init__(self, name: str, value: object, expected: str) -> None:
        self.name, self.value, self.expected = name, value, expected
        super().__init__(f"invalid {name} {value!r}: expected {expected}")


class PlanningError(KnotlogError):
    """A planner found nothing in the scene to plan for (for example, no rope)."""

    def __init__(self, primitive: str, why: str) -> None:
        self.primitive, self.why = primitive, why
        super().__init__(f"cannot plan {primitive}: {why}")
