"""Ready-made views over the index, (re)created by every `knotlog index` run.

docs/index.md documents each one (checked by a test); `knotlog query 'FROM label_counts'`.
"""

from __future__ import annotations

VIEWS: dict[str, str] = {
    # Steps per label, with the share of all steps.
    "label_counts": """
        SELECT label, count(*) AS steps,
               round(100.0 * count(*) / sum(count(*)) OVER (), 1) AS percent
        FROM steps
        GROUP BY label
        ORDER BY label = 'failure', steps DESC, label
    """,
    # Per attempted primitive and failure reason: failures, attempts of that primitive,
    # and the reason's share of those attempts.
    "failure_reasons": """
        WITH attempts AS (SELECT attempted, count(*) AS attempts FROM steps GROUP BY attempted)
        SELECT s.attempted, s.reason, count(*) AS failures, a.attempts,
               round(100.0 * count(*) / a.attempts, 1) AS percent_of_attempts
        FROM steps s JOIN attempts a USING (attempted)
        WHERE s.label = 'failure'
        GROUP BY s.attempted, s.reason, a.attempts
        ORDER BY s.attempted, failures DESC, s.reason
    """,
    # One row per episode: its outcome and labels in step order.
    "episode_outcomes": """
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
}


def create_statements() -> list[str]:
    return [f"CREATE OR REPLACE VIEW {name} AS {sql.strip()}" for name, sql in VIEWS.items()]
