"""Ready-made views over the index: `VIEWS`, (re)created by every `knotlog index` run,
and `EVALUATION_VIEWS` over the `oof_predictions` table, (re)created by `knotlog evaluate`
when it writes that table (DuckDB binds a view when it is made, so it cannot exist
before its table does).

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


# Per evaluation, feature set and attempted primitive (NULL: all of them; '' inside,
# where NULL would not join), the steps'
# predictions pooled over the outer repeats. Sums of floats are folded in a stated order
# (list_reduce), so that `knotlog.analysis.evaluate.failure_detection` gives the same
# numbers to the last bit; the rest are ratios of counts.
_FAILURE_DETECTION = """
    WITH pooled AS (
        SELECT settings_hash, dataset_hash, feature_set, attempted, repeat, episode_id,
               step, label = 'failure' AS failed, correct, confidence, p_failure
        FROM oof_predictions
        UNION ALL
        SELECT settings_hash, dataset_hash, feature_set, '', repeat, episode_id, step,
               label = 'failure', correct, confidence, p_failure
        FROM oof_predictions
    ),
    thresholds AS (
        SELECT settings_hash, dataset_hash, feature_set, attempted, p_failure,
               count(*) FILTER (WHERE failed) AS pos, count(*) FILTER (WHERE NOT failed) AS neg
        FROM pooled GROUP BY ALL
    ),
    cumulative AS (
        SELECT *, sum(pos) OVER above AS tp, sum(neg) OVER above AS fp
        FROM thresholds
        WINDOW above AS (PARTITION BY settings_hash, dataset_hash, feature_set, attempted
                         ORDER BY p_failure DESC ROWS UNBOUNDED PRECEDING)
    ),
    curve AS (
        SELECT settings_hash, dataset_hash, feature_set, attempted,
               sum(pos) AS positives, sum(neg) AS negatives,
               max(tp) FILTER (WHERE tp / (tp + fp) >= 0.8::DOUBLE) AS tp_80,
               max(tp) FILTER (WHERE tp / (tp + fp) >= 0.9::DOUBLE) AS tp_90,
               sum(neg * (2 * (tp - pos) + pos)) AS twice_auc,
               list_reduce(list(pos * tp / (tp + fp) ORDER BY p_failure DESC),
                           lambda a, b: a + b) AS precision_sum
        FROM cumulative GROUP BY ALL
    ),
    bins AS (
        SELECT settings_hash, dataset_hash, feature_set, attempted,
               least(floor(confidence * 10), 9) AS bin,
               count(*) FILTER (WHERE correct) AS n_correct,
               list_reduce(list(confidence ORDER BY repeat, episode_id, step),
                           lambda a, b: a + b) AS confidence_sum
        FROM pooled GROUP BY ALL
    ),
    calibration AS (
        SELECT settings_hash, dataset_hash, feature_set, attempted,
               list_reduce(list(abs(n_correct - confidence_sum) ORDER BY bin),
                           lambda a, b: a + b) AS gap_sum
        FROM bins GROUP BY ALL
    ),
    counts AS (
        SELECT settings_hash, dataset_hash, feature_set, attempted,
               count(DISTINCT repeat) AS repeats, count(*) AS n_predictions,
               count(DISTINCT (episode_id, step)) AS n_steps,
               count(DISTINCT (episode_id, step)) FILTER (WHERE failed) AS n_failures
        FROM pooled GROUP BY ALL
    )
    SELECT settings_hash, dataset_hash, feature_set, nullif(attempted, '') AS attempted,
           repeats, n_steps, n_failures,
           CASE WHEN positives > 0 THEN coalesce(tp_80, 0) / positives ELSE 0.0 END
               AS recall_at_precision_80,
           CASE WHEN positives > 0 THEN coalesce(tp_90, 0) / positives ELSE 0.0 END
               AS recall_at_precision_90,
           CASE WHEN positives > 0 AND negatives > 0
                THEN twice_auc / (2 * positives * negatives) END AS auroc,
           CASE WHEN positives > 0 THEN precision_sum / positives END AS average_precision,
           gap_sum / n_predictions AS calibration_error
    FROM counts
    JOIN curve USING (settings_hash, dataset_hash, feature_set, attempted)
    JOIN calibration USING (settings_hash, dataset_hash, feature_set, attempted)
    ORDER BY settings_hash, dataset_hash, feature_set, attempted NULLS LAST
"""

EVALUATION_VIEWS: dict[str, View] = {
    "failure_detection": View(
        "per evaluation, feature set and attempted primitive (NULL: all): how well the "
        "out-of-fold p_failure flags failures (recall at precision 0.8 and 0.9, AUROC, "
        "average precision) and the confidences' calibration error; after knotlog evaluate",
        _FAILURE_DETECTION,
    ),
}


def create_statements(views: dict[str, View] | None = None) -> list[str]:
    """The statements that (re)create `views` (default: `VIEWS`)."""
    chosen = VIEWS if views is None else views
    return [f"CREATE OR REPLACE VIEW {name} AS {v.sql.strip()}" for name, v in chosen.items()]
