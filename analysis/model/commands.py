"""`knotlog train` and `knotlog predict`, added to the `knotlog` program through
`knotlog.cli.COMMAND_MODULES`. Top-level imports stay light: scikit-learn, DuckDB and the
feature code load when a command runs."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from knotlog.analysis import feature_kinds
from knotlog.analysis.commands import DEFAULT_QUERY_DB as DEFAULT_DB
from knotlog.analysis.commands import add_db_argument, add_format_argument, add_solver_argument
from knotlog.analysis.evaluate.settings import C_RANGE, MAX_SEED, EvaluationSettings
from knotlog.core.cli import PROG, Command, Example, float_in, int_in, warn
from knotlog.core.errors import KnotlogError
from knotlog.core.progress import Status, add_progress_argument

MODEL_SUFFIX = ".knotlog-model"
_MODEL_DIR = str(Path(DEFAULT_DB).parent)  # where `knotlog train` writes by default
_MODEL = f"{_MODEL_DIR}/model-tsc{MODEL_SUFFIX}"


def default_model_path(db_path: Path, kind: str) -> Path:
    return db_path.parent / f"model-{kind}{MODEL_SUFFIX}"


def _c_value(text: str) -> float | None:
    if text == "auto":
        return None
    try:
        return float_in(*C_RANGE)(text)
    except argparse.ArgumentTypeError:
        low, high = C_RANGE
        raise argparse.ArgumentTypeError(
            f"expected auto or a number in [{low:g}, {high:g}], got {text!r}"
        ) from None


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    add_db_argument(parser, "the index with features")
    parser.add_argument(
        "--features",
        choices=feature_kinds.names(),
        default="tsc",
        help="the feature set the model classifies (default: tsc)",
    )
    parser.add_argument(
        "--C",
        type=_c_value,
        default=None,
        metavar="auto|VALUE",
        help=f"the SVM's C, {C_RANGE[0]:g} to {C_RANGE[1]:g}; auto (default): chosen by "
        "stratified 5-fold cross-validation over the evaluation's grid",
    )
    parser.add_argument(
        "--seed",
        type=int_in(0, MAX_SEED),
        default=0,
        metavar="S",
        help=f"folds' shuffle seed, 0 to {MAX_SEED} (default: 0)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        metavar="FILE",
        help=f"the model file (default: <db folder>/model-<features>{MODEL_SUFFIX})",
    )
    add_solver_argument(parser)
    add_progress_argument(parser)


def run_train(args: argparse.Namespace) -> int:
    from knotlog.analysis.model import modelfile

    started = time.perf_counter()
    db_path: Path = args.db
    kind: str = args.features
    out: Path = args.out or default_model_path(db_path, kind)
    if out.is_dir():  # found before the training, not after it
        raise KnotlogError(f"--out {out}: is a folder; give the model file's name")
    settings = EvaluationSettings(seed=args.seed, solver=args.solver)
    with Status(args.progress, f"train: loading the {kind} features of {db_path} and fitting"):
        from knotlog.analysis.model.train import train  # scikit-learn: a second to import

        trained = train(db_path, kind, args.C, settings)
    model = trained.model
    digest = modelfile.save(model, out)
    selection = model.selection
    if selection["method"] == "given":
        how = "given"
    else:
        scores = ", ".join(
            f"{c:g} {100 * s:.1f}%"
            for c, s in zip(selection["grid"], selection["mean_accuracy"], strict=True)
        )
        folds = selection["folds"]
        how = f"chosen by stratified {folds}-fold cross-validation (accuracy: {scores})"
    counts = ", ".join(f"{c} {n}" for c, n in model.training["class_counts"].items())
    lines = [
        f"steps      {model.training['n_steps']} ({trained.n_episodes} episodes)",
        f"features   {kind} ({model.n_features} values, params {model.params_hash[:12]})",
        f"classes    {len(model.classes)}: {counts}",
        f"C          {model.C:g}, {how}",
        *(["solver     liblinear (the scalable path)"] if "solver" in selection else []),
        f"fit        training-set accuracy {100 * trained.training_accuracy:.1f}% "
        "(optimistic: see `knotlog evaluate` for held-out errors)",
        *(f"note       {n}" for n in trained.notes),
        f"model      {out} ({out.stat().st_size} bytes, sha256 {digest[:16]})",
        f"time       {time.perf_counter() - started:.1f} s",
    ]
    print("\n".join(lines), flush=True)
    return 0


def add_predict_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", type=Path, metavar="MODEL", help="a model file (knotlog train)")
    parser.add_argument(
        "episodes",
        nargs="*",
        type=Path,
        metavar="EPISODE",
        help="episode files (.mcap) to classify; their features are computed from them",
    )
    parser.add_argument(
        "--db",
        type=Path,
        metavar="FILE",
        help=f"classify every indexed step from the index's features and write its "
        f"predictions table (the default without EPISODEs: {DEFAULT_DB})",
    )
    add_format_argument(parser, summary="; with csv and json the summary goes to stderr")
    add_progress_argument(parser)


def run_predict(args: argparse.Namespace) -> int:
    if args.episodes and args.db is not None:
        print(f"{PROG}: error: give EPISODE files or --db, not both", file=sys.stderr)
        return 2
    with Status(args.progress, f"predict: reading {args.model}"):  # the imports take a second
        from knotlog.analysis import query
        from knotlog.analysis.model import modelfile, prediction
        from knotlog.analysis.model.in_sample import IN_SAMPLE

        model = modelfile.load(args.model)
    started = time.perf_counter()
    summary: list[str] = []
    held_out: list[str] = []
    if args.episodes:
        with Status(args.progress, f"predict: classifying the steps of {len(args.episodes)} files"):
            found = [
                p for path in args.episodes for p in prediction.predict_file(model, path, warn=warn)
            ]
    else:
        db_path: Path = args.db or Path(DEFAULT_DB)
        with Status(args.progress, f"predict: classifying the steps of {db_path}"):
            indexed = prediction.predict_index(model, db_path)
            found = indexed.steps
            if indexed.in_sample:
                from knotlog.analysis.model.in_sample import held_out_line

                held_out.append(held_out_line(db_path, model, indexed.dataset_hash))
            n_rows = prediction.write_predictions(db_path, model.sha256, found)
        summary.append(
            f"index      {db_path}: {len(found)} predictions of model {model.sha256[:16]} "
            f"written ({n_rows} rows in predictions)"
        )
    names = ["episode", "step", "label", "predicted", "confidence"]
    rows = [(p.episode, p.step, p.label, p.predicted, round(p.confidence, 4)) for p in found]
    query.write(names, rows, args.format)
    known = [p for p in found if p.label]
    correct = sum(p.label == p.predicted for p in known)
    summary[:0] = [
        f"model      {args.model} ({model.kind}, {len(model.classes)} classes, C {model.C:g})",
        f"steps      {len(found)}; predicted = label for {correct} of {len(known)}"
        + (f" ({100 * correct / len(known):.1f}%)" if known else "")
        + (f"; {IN_SAMPLE}" if held_out else ""),
        *(f"held-out   {line}" for line in held_out),
    ]
    summary.append(f"time       {time.perf_counter() - started:.1f} s")
    stream = sys.stdout if args.format == "table" else sys.stderr
    print("\n" + "\n".join(summary) if stream is sys.stdout else "\n".join(summary), file=stream)
    return 0


COMMANDS: list[Command] = [
    Command(
        "train",
        "train the SVM on every indexed step's features and write a model file",
        add_train_arguments,
        run_train,
        examples=(
            Example(
                "knotlog train",
                f"the TSC model, C by cross-validation, into {_MODEL_DIR}/model-tsc{MODEL_SUFFIX}",
            ),
            Example(
                "knotlog train --features vfh --C 1",
                f"the VFH baseline's model with C = 1, into {_MODEL_DIR}/model-vfh{MODEL_SUFFIX}",
            ),
        ),
    ),
    Command(
        "predict",
        "classify steps with a model file: the index's (--db) or episode files'",
        add_predict_arguments,
        run_predict,
        examples=(
            Example(
                f"knotlog predict {_MODEL} --db {DEFAULT_DB}",
                "every indexed step, into the index's predictions table",
            ),
            Example(
                f"knotlog predict {_MODEL} {_MODEL_DIR}/episode-3.mcap --format csv",
                "the steps of one episode file, as CSV",
            ),
        ),
    ),
]
