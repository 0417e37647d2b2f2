"""One episode file that need not be indexed, read as the index reads it, and its steps'
features computed as `knotlog features` computes them.

The file is scanned by the indexer (`knotlog.analysis.index.scan`, with its clouds), its rows put
in an in-memory DuckDB, and `knotlog.analysis.features.store.plan` turns them into the same
`EpisodeTask` (steps, trajectories, clouds, camera position) a `knotlog features` run
builds from an index with `--clouds`; `store.compute` computes the vectors. Nothing of
the decoding or of the features is redone here.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis import feature_kinds
from knotlog.analysis.features.base import StepFeatures
from knotlog.analysis.features.samples import StepSample
from knotlog.analysis.features.store import EpisodeTask, step_sample
from knotlog.analysis.features.vectors import FEATURES_DDL
from knotlog.analysis.model.errors import ModelMismatchError
from knotlog.analysis.model.modelfile import Model
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened

_ALL = "_all"  # the one "kind" the plan is asked for: every step


@dataclass(frozen=True)
class EpisodeFile:
    path: Path
    content_hash: str
    status: str  # "ok", or "recovered": cut short, read up to its last complete chunk
    steps: tuple[int, ...]
    labels: tuple[str, ...]  # each step's recorded label
    task: EpisodeTask  # every step, with its trajectories and cloud
    loss: str | None = None  # what a file cut short lost, one line; None when complete

    def samples(self) -> list[StepSample]:
        """Each step's `StepSample`, as `store.compute` builds it."""
        clouds = self.task.clouds or {}
        return [step_sample(self.task, s, clouds) for s in self.steps]


def read_episode(path: Path) -> EpisodeFile:
    """The steps of the episode file at `path`; a one-line `KnotlogError` when it cannot
    be read as one."""
    import duckdb

    from knotlog.analysis.features import store
    from knotlog.analysis.index import keys, recovery
    from knotlog.analysis.index.scan import FileIdentity, scan
    from knotlog.schemas.mcapio.damage import DamagedFileError

    try:
        data = path.read_bytes()
        mtime_ns = path.stat().st_mtime_ns
    except FileNotFoundError:
        raise KnotlogError(f"{path}: no such episode file") from None
    except OSError as e:
        raise KnotlogError(f"{path}: cannot read: {e.strerror or e}") from e
    digest = hashlib.sha256(data).hexdigest()
    folder = path.resolve().parent
    identity = FileIdentity(keys.file_key(path, folder), len(data), mtime_ns, digest)
    try:
        rows = scan(data, identity, 0, clouds=True)
    except DamagedFileError as e:
        raise KnotlogError(f"{path}: {' '.join(e.message.split())}") from e
    steps = rows.rows["steps"]
    if not steps.num_rows:
        raise KnotlogError(f"{path}: the episode has no steps")
    con = duckdb.connect()
    try:
        for name in ("episodes", "steps", "trajectories", "clouds"):
            con.register(name, rows.rows[name])
        con.execute(FEATURES_DDL)
        # `plan` resolves the episode's path against the index's folder: the file's own.
        tasks, _ = store.plan(con, folder / "-", {_ALL: ""})
    finally:
        con.close()
    (task,) = tasks
    label_of = dict(
        zip(steps.column("step").to_pylist(), steps.column("label").to_pylist(), strict=True)
    )
    loss = None
    if rows.status == "recovered":
        last_step, _, last_end_ns = task.steps[-1]
        loss = recovery.loss(
            path.name,
            n_steps=len(task.steps),
            last_step=last_step,
            last_end_ns=last_end_ns,
            recorded_steps=rows.recorded_steps,
            using="classifying",
        )
    return EpisodeFile(
        path=path,
        content_hash=digest,
        status=rows.status,
        steps=tuple(s for s, _, _ in task.steps),
        labels=tuple(str(label_of[s]) for s, _, _ in task.steps),
        task=task,
        loss=loss,
    )


def transformer(model: Model) -> StepFeatures:
    """The model's feature transformer, fitted, with the model's parameters; a
    `ModelMismatchError` when this knotlog's transformer does not give the model's
    parameter hash or vector length."""
    try:
        estimator = feature_kinds.make_estimators([model.kind], {model.kind: model.params})[
            model.kind
        ]
    except (KnotlogError, TypeError) as e:
        raise ModelMismatchError(
            f"the model's {model.kind} parameters do not fit this knotlog's transformer: "
            f"{flattened(e)}"
        ) from e
    got = feature_kinds.estimator_hash(model.kind, estimator)
    if got != model.params_hash or got != feature_kinds.params_hash(model.kind, model.params):
        raise ModelMismatchError(
            f"the model's {model.kind} parameters give hash {got[:12]} with this knotlog, "
            f"not the model's {model.params_hash[:12]}"
        )
    n = int(getattr(estimator, "n_features_out_", -1))
    if n != model.n_features:
        raise ModelMismatchError(
            f"the {model.kind} transformer gives {n} values per step, the model takes "
            f"{model.n_features}"
        )
    return estimator


def episode_features(
    episode: EpisodeFile, kind: str, estimator: StepFeatures
) -> NDArray[np.float64]:
    """(n_steps, n_features): each step's vector, by `store.compute`."""
    from knotlog.analysis.features import store

    task = replace(episode.task, kinds={s: [kind] for s in episode.steps})
    result = store.compute(task, {kind: estimator})
    vectors = {step: vector for step, _, vector in result.rows}
    return np.stack([np.asarray(vectors[s], np.float64) for s in episode.steps])
