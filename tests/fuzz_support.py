"""The fuzz tests' property and budgets: index a file's bytes as `knotlog index` does
(`scan`, in this process), and check that it gives rows or a `DamagedFileError` and
nothing else, within a memory bound, and never rows marked clean for a file the mcap
library cannot read with its CRC checks (the inputs: `fuzz_inputs`)."""

from __future__ import annotations

import contextlib
import io
import os
import random
import signal
import tracemalloc
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

import pytest
from hypothesis import HealthCheck, settings
from hypothesis import seed as hypothesis_seed
from mcap.reader import NonSeekingReader, make_reader

from knotlog.analysis.index.scan import FileIdentity, scan
from knotlog.analysis.index.tables import ERROR_KINDS
from knotlog.schemas.mcapio.damage import DamagedFileError
from knotlog.schemas.mcapio.inflate import MAX_INFLATION

# What indexing a file may hold at once: its chunks decompressed (at most MAX_INFLATION
# times its size), one by one and joined, and a few machine integers per message (fewer
# bytes than its record) as it is walked and made rows: under 4 times what the chunks
# inflate to (a bomb of empty messages comes to 3.6), and a fixed allowance.
_PER_BYTE, _FIXED = 4 * MAX_INFLATION + 16, 16 << 20

# Budgets: `just test` runs a few hundred examples, derandomized (the same inputs every
# run); the slow tests (`just test-all`) over 100,000, from a seed printed at the end of
# the run (KNOTLOG_FUZZ_SEED=N repeats a run, KNOTLOG_FUZZ_SCALE=X runs X times as many).
SEED = int(os.environ.get("KNOTLOG_FUZZ_SEED") or random.SystemRandom().randrange(2**32))
SCALE = float(os.environ.get("KNOTLOG_FUZZ_SCALE") or 1)
_SLOW = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example]
tried: Counter[tuple[str, str]] = Counter()  # inputs indexed: (run, outcome) -> how many


@dataclass(frozen=True)
class Budget:
    """How many inputs a fuzz test tries: a short run's the same every time (`just test`),
    a long run's random from SEED (`just test-all`: the tests marked slow)."""

    run: str  # "short" or "long"
    examples: int

    def __call__(self, test: Callable[..., None]) -> Callable[..., None]:
        """`test`, a hypothesis test, with this budget."""
        chosen = settings(
            max_examples=self.examples,
            derandomize=self.run == "short",
            database=None,
            deadline=None,
            suppress_health_check=_SLOW,
        )(test)
        return chosen if self.run == "short" else hypothesis_seed(SEED)(chosen)


def budgets(short: int, long: int) -> list[Any]:
    """The `budget` parameters of a fuzz test: `short` examples, and `long` (times SCALE)
    in a test marked slow."""
    return [
        pytest.param(Budget("short", short), id="short"),
        pytest.param(
            Budget("long", max(1, round(long * SCALE))), id="long", marks=pytest.mark.slow
        ),
    ]


T = TypeVar("T")
TIME_LIMIT_S = 10.0  # per file: the largest real one here takes 50 ms


class TookTooLong(BaseException):  # not an Exception: nothing may catch it as damage
    pass


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise TookTooLong in what runs longer than `seconds` (SIGALRM: main thread only)."""

    def expired(signum: int, frame: object) -> None:
        raise TookTooLong(f"took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def held(run: Callable[[], T]) -> tuple[T, int]:
    """What `run()` returns, and the most memory it held meanwhile (tracemalloc)."""
    tracemalloc.start()
    try:
        out = run()
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@dataclass(frozen=True)
class Indexed:
    status: str  # "ok", "recovered" or "error"
    kind: str | None  # of the error


def index_bytes(data: bytes, run: str, *, clouds: bool = False) -> Indexed:
    """Index the file's content as `knotlog index` does (`--clouds`: `clouds`), checking
    what it may do."""
    identity = FileIdentity("fuzz.mcap", len(data), 0, "0")

    def indexed() -> tuple[str, str | None]:
        with time_limit(TIME_LIMIT_S):
            try:
                found = scan(memoryview(data), identity, 1, clouds=clouds)
            except DamagedFileError as e:
                assert e.kind in ERROR_KINDS, e.kind
                assert e.message and "\n" not in e.message.strip(), repr(e.message)
                return ("error", e.kind)
            return (found.status, None)

    outcome, peak = held(indexed)
    bound = _PER_BYTE * len(data) + _FIXED
    assert peak <= bound, f"{peak} bytes held indexing {len(data)} bytes (bound {bound})"
    tried[run, outcome[1] or outcome[0]] += 1
    return Indexed(*outcome)


def mcap_reads(data: bytes) -> bool:
    """Whether the mcap library reads every message of the file, checking its CRCs."""
    try:
        for reader in (
            make_reader(io.BytesIO(data), validate_crcs=True),
            NonSeekingReader(io.BytesIO(data), validate_crcs=True),
        ):
            for _ in reader.iter_messages(log_time_order=False):
                pass
    except Exception:
        return False
    return True


def check(data: bytes, run: str, *, crcs: bool = True, clouds: bool = False) -> Indexed:
    """`index_bytes`; and a file marked clean must be one the mcap library reads, checking
    its CRCs (`crcs`: the file has them; without, damage can be seen by structure only,
    and the index need not see what it does not read, such as the header record)."""
    found = index_bytes(data, run, clouds=clouds)
    if crcs and found.status == "ok":
        assert mcap_reads(data), "indexed as clean, but the mcap library cannot read it"
    return found


def summary() -> str | None:
    """What the long run tried, when there was one: inputs, outcomes, seed."""
    runs = {run: sum(n for (r, _), n in tried.items() if r == run) for run in ("short", "long")}
    if not runs["long"]:
        return None
    outcomes = ", ".join(f"{n} {what}" for (run, what), n in sorted(tried.items()) if run == "long")
    return (
        f"fuzz: {runs['long']} inputs indexed in the long run ({outcomes}), from seed {SEED} "
        f"(KNOTLOG_FUZZ_SEED={SEED} repeats it); {runs['short']} in the short run"
    )
