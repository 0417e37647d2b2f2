# knotlog tasks. `just setup` once, then `just demo` / `just test`.
set shell := ["bash", "-euo", "pipefail", "-c"]

venv := ".venv"
py := venv + "/bin/python"

# Create the virtual environment and install knotlog with its dev tools.
setup:
    bash .ci/setup

# Record the default dataset (~300 steps) into logs/default, summarise a file of it, then
# index the dataset (logs/default/index.duckdb) and print its label counts.
demo:
    {{py}} -m recorder.cli record --out logs/default --steps 300 --seed 0 --workers 2 --overwrite
    {{py}} -m recorder.cli info logs/default/episode-0.mcap
    {{py}} -m recorder.cli index logs/default
    {{py}} -m recorder.cli query "FROM label_counts" --db logs/default/index.duckdb

# Fast test suite (< 15 minutes).
test *ARGS:
    {{py}} -m pytest -q {{ARGS}}

# Every test, including the slow ones.
test-all *ARGS:
    {{py}} -m pytest -q -m "" {{ARGS}}

# ruff and mypy --strict on the packages.
lint:
    {{venv}}/bin/ruff check recorder analysis schemas tests bench
    {{venv}}/bin/ruff format --check recorder analysis schemas tests bench
    {{venv}}/bin/mypy recorder analysis schemas

# Benchmarks: print side-by-side tables.
bench:
    {{py}} -m bench.simulation
    {{py}} -m bench.logging
    {{py}} -m bench.index
    {{py}} -m bench.features

# Regenerate schemas/generated/ from schemas/knotlog/*.proto (protoc from grpcio-tools).
schemas:
    {{py}} -m schemas.build
