"""The labels a step's result carries (`StepResult.label` in step_result.proto): the name
of the primitive the step accomplished, or `LABEL_FAILURE` when it accomplished none.
Part of the log contract, spelled once: the recorder writes it, analysis reads it."""

from __future__ import annotations

LABEL_FAILURE = "failure"
