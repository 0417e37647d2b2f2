# knotlog tasks. `just setup` once, then `just demo` / `just test`.
set shell := ["bash", "-euo", "pipefail", "-c"]

venv := ".venv"
py := venv + "/bin/python"
latest := ".venv-latest"  # the newest versions pyproject.toml allows (`just setup-latest`)

# Create the virtual environment and install knotlog with its dev tools, from the lock.
setup:
    bash .ci/setup

# The same in .venv-latest, with the newest versions pyproject.toml allows instead of the lock.
setup-latest:
    KNOTLOG_UNLOCKED=1 KNOTLOG_VENV={{latest}} bash .ci/setup

# Rewrite lock/ with the newest versions pyproject.toml allows (installed in a throwaway venv).
lock:
    bash .ci/lock

# The main job: record the default dataset (~300 steps) into logs/default, summarise one
# file, index it, compute the features, evaluate them (the paper's Table 1 and beyond, in
# logs/default/report), train the TSC model and write a rerun review of one episode.
demo:
    {{py}} -m knotlog record --out logs/default --steps 300 --seed 0 --workers 2 --overwrite
    {{py}} -m knotlog info logs/default/episode-0.mcap
    {{py}} -m knotlog index logs/default
    {{py}} -m knotlog query "FROM label_counts" --db logs/default/index.duckdb
    {{py}} -m knotlog features --db logs/default/index.duckdb --workers 2
    {{py}} -m knotlog evaluate --db logs/default/index.duckdb --out logs/default/report --workers 2
    {{py}} -m knotlog train --db logs/default/index.duckdb --features tsc --out logs/default/model-tsc.knotlog-model
    {{py}} -m knotlog review logs/default/episode-3.mcap --model logs/default/model-tsc.knotlog-model --save logs/default/review-episode-3.rrd
    @echo "open the review with: .venv/bin/rerun logs/default/review-episode-3.rrd"

# A larger study: ~3,000 steps into logs/study (about 80 minutes on 2 cores), indexed,
# featurised and evaluated with nested cross-validation and the curves (logs/study/report).
# `just study 1500`: fewer steps. `just study ray=ADDRESS`: record, features and evaluate
# run as Ray tasks on the cluster at ADDRESS (`auto`: the one `ray start` made here;
# `local`: a Ray instance started for each command; see docs/scaling.md).
study *ARGS:
    #!/usr/bin/env bash
    set -euo pipefail
    steps=3000 ray=() workers=(--workers 2)
    for arg in {{ARGS}}; do
        case "$arg" in
            ray=?*) ray=(--ray "${arg#ray=}") workers=() ;;
            steps=?*) steps=${arg#steps=} ;;
            *[!0-9]* | "") echo "just study: expected STEPS or ray=ADDRESS, got '$arg'" >&2; exit 2 ;;
            *) steps=$arg ;;
        esac
    done
    {{py}} -m knotlog record --out logs/study --steps "$steps" --seed 1 --resume "${workers[@]}" "${ray[@]}"
    {{py}} -m knotlog index logs/study
    {{py}} -m knotlog features --db logs/study/index.duckdb --kind tsc,vfh,traj "${workers[@]}" "${ray[@]}"
    {{py}} -m knotlog evaluate --db logs/study/index.duckdb --features tsc,vfh,traj --protocol nested --out logs/study/report "${workers[@]}" "${ray[@]}"

# The closed loop (docs/guard.md): the TSC, VFH and trajectory-only models trained on
# logs/study (base seed 1; 1,500 steps are recorded first when it has no index), then
# `knotlog guard-study` on EPISODES episodes of base seed 2, unguarded and guarded by each
# model with K = 1, 2, 4, 8, into logs/guard-study (about 20 minutes per run of 200
# episodes on 2 cores: ten runs). Run again, it records only what it lacks.
guard-study EPISODES="200":
    #!/usr/bin/env bash
    set -euo pipefail
    if [ ! -e logs/study/index.duckdb ]; then
        {{py}} -m knotlog record --out logs/study --steps 1500 --seed 1 --resume --workers 2
        {{py}} -m knotlog index logs/study
    fi
    {{py}} -m knotlog features --db logs/study/index.duckdb --kind tsc,vfh,traj --workers 2
    for kind in tsc vfh traj; do
        {{py}} -m knotlog train --db logs/study/index.duckdb --features "$kind" --progress never
    done
    {{py}} -m knotlog guard-study --seed 2 --episodes {{EPISODES}} --workers 2 \
        --model logs/study/model-tsc.knotlog-model --model logs/study/model-vfh.knotlog-model \
        --model logs/study/model-traj.knotlog-model --out logs/guard-study

# Fast test suite (< 15 minutes).
test *ARGS:
    {{py}} -m pytest -q {{ARGS}}

# The fast test suite from the lock (.venv), then with the newest allowed versions (.venv-latest).
test-both *ARGS:
    bash .ci/setup
    KNOTLOG_UNLOCKED=1 KNOTLOG_VENV={{latest}} bash .ci/setup
    failed=""; \
    echo "== from the lock ({{venv}})"; {{py}} -m pytest -q {{ARGS}} || failed="$failed lock"; \
    echo "== newest allowed ({{latest}})"; {{latest}}/bin/python -m pytest -q {{ARGS}} || failed="$failed newest"; \
    if [ -n "$failed" ]; then echo "test-both: failed with:$failed" >&2; exit 1; fi

# Every test, including the slow ones: the fuzz tests' long run among them (over 100,000
# hostile inputs, about 20 minutes; its seed is printed at the end, KNOTLOG_FUZZ_SEED=N
# repeats it).
test-all *ARGS:
    {{py}} -m pytest -q -m "" {{ARGS}}

# ruff, and mypy --strict on the one import package (`knotlog`, as pyproject.toml says).
lint:
    {{venv}}/bin/ruff check knotlog core schemas recorder analysis guard tests bench
    {{venv}}/bin/ruff format --check knotlog core schemas recorder analysis guard tests bench
    {{venv}}/bin/mypy

# Benchmarks: print tables, write bench/results/*.json; bench.page makes docs/performance.md.
# tests/test_bench_smoke.py runs each at a tiny size, so this recipe keeps working.
bench:
    {{py}} -m bench.simulation
    {{py}} -m bench.logging
    {{py}} -m bench.record_scaling
    {{py}} -m bench.index
    {{py}} -m bench.features
    {{py}} -m bench.features_scaling
    {{py}} -m bench.evaluate
    {{py}} -m bench.evaluate_scaling
    {{py}} -m bench.review
    {{py}} -m bench.guard
    {{py}} -m bench.page

# Regenerate schemas/generated/ from schemas/knotlog/*.proto (protoc from grpcio-tools).
schemas:
    {{py}} -m knotlog.schemas.build
