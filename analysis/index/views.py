"""Ready-made views over the index, (re)created by every `knotlog index` run.

docs/index.md documents each one (checked by a test); `knotlog query 'FROM label_counts'`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class View:
    about: str  # what a row is, in one line (`knotlog query --help` lists it)
    sql: str


VIEWS: dict[str, View] = {
    "label_counts": View(
        "steps per label, with the share of all steps",
        """
        SELECT label, count(*) AS steps,
               round(100.0 * count(*) / sum(count(*)) OVER (), 1) AS percent
        FROM steps
        GROUP BY label
        ORDER BY label = 'failure', steps DESC, label
    """,
    ),
    "failure_reasons": View(
        "per attempted primitive and failure reason: failures, the primitive's attempts, "
        "the reason's share of them",
        """
        WITH attempts AS (SELECT attempted, count(*) AS attempts FROM steps GROUP BY attempted)
        SELECT s.attempted, s.reason, count(*) AS failures, a.attempts,
               round(100.0 * count(*) / a.attempts, 1) AS percent_of_attempts
        FROM steps s JOIN attempts a USING (attempted)
        WHERE s.label = 'failure'
        GROUP BY s.attempted, s.reason, a.attempts
        ORDER BY s.attempted, failures DESC, s.reason
    """,
    ),
    "episode_outcomes": View(
        "one row per episode: its status, successes, failures, knot tied, labels in step order",
        """
        SELECT e.episode_id, e.path, e.seed, e.status, e.n_steps,
               count(s.step) FILTER (WHERE s.label <> 'failure') AS successes,
               count(s.step) FILTER (WHERE s.label = 'failure') AS failures,
               e.knot_tied,
               coalesce(list(s.label ORDER BY s.step) FILTER (WHERE s.step IS NOT NULL), [])
                   AS labels,
               e.duration_s
        FROM episodes e LEFT JOIN steps s USING (episode_id)
        GROUP BY e.episode_id, e.path, e.seed, e.status, e.n_steps, e.knot_tied, e.duration_s
        ORDER BY e.seed, e.path
    """,
    ),
}


def create_statements() -> list[str]:
    return [f"CREATE OR REPLACE VIEW {name} AS {v.sql.strip()}" for name, v in VIEWS.items()]
