"""Where a report comes from: knotlog's version, the lock the environment was installed
from, the command, the dataset's and the settings' hashes. No time and no host name, so
the same run gives the same bytes."""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import knotlog
from knotlog.analysis.evaluate.captions import Captions

# The lock `.ci/setup` installs from, beside the package in a clone of the repository.
LOCK = Path(knotlog.__file__).resolve().parents[1] / "lock" / "constraints.txt"
# Options that change no number of the report (docs/reproducibility.md): the markdown's
# command leaves them out, so runs that differ only in them give the same report.md.
NEUTRAL_OPTIONS = {
    "--workers": "value",
    "--progress": "value",
    "--out": "value",
    "--ray": "optional",
}


@dataclass(frozen=True)
class Lock:
    """The lock file, its SHA-256, and the installed packages that differ from its pins."""

    path: str
    sha256: str
    differing: tuple[str, ...]  # "name installed (lock: pinned)", sorted


@dataclass(frozen=True)
class Provenance:
    version: str
    lock: Lock | None  # None: no lock beside this install (not a clone of the repository)
    command: tuple[str, ...]  # as given, the program named `knotlog`
    dataset_hash: str
    settings_hash: str


def read_lock(path: Path = LOCK) -> Lock | None:
    """The lock at `path` against the installed distributions; None if there is none."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    installed = {_canonical(d.metadata["Name"]): d.version for d in metadata.distributions()}
    differing = []
    for line in data.decode().splitlines():
        name, _, pinned = line.split("#")[0].strip().partition("==")
        have = installed.get(_canonical(name))
        if name and have != pinned:
            differing.append(f"{name} {have or 'absent'} (lock: {pinned})")
    return Lock(f"lock/{path.name}", hashlib.sha256(data).hexdigest(), tuple(sorted(differing)))


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def shown_command(command: tuple[str, ...]) -> tuple[str, ...]:
    """`command` without the options that change no number (`NEUTRAL_OPTIONS`) and
    their values."""
    out: list[str] = []
    words = list(command)
    while words:
        word = words.pop(0)
        option = word.split("=", 1)[0]
        if option not in NEUTRAL_OPTIONS:
            out.append(word)
        elif "=" not in word and words:
            value = NEUTRAL_OPTIONS[option]
            if value == "value" or (value == "optional" and not words[0].startswith("-")):
                words.pop(0)
    return tuple(out)


def provenance_lines(provenance: Provenance, captions: Captions) -> list[str]:
    """The report's last section: a table of where it comes from."""
    lock = provenance.lock
    if lock is None:
        lock_cell = "none beside this install (not a clone of the repository)"
    else:
        matches = (
            "the environment holds every pin"
            if not lock.differing
            else f"the environment differs in {len(lock.differing)}: {', '.join(lock.differing)}"
        )
        lock_cell = f"`{lock.path}` sha256 `{lock.sha256}`; {matches}"
    command = " ".join(shown_command(provenance.command)).replace("|", "\\|")
    return [
        "## Provenance",
        "",
        *captions.table(
            "Where this report comes from. The command leaves out the options that change "
            "no number (--workers, --progress, --out, --ray); report.json holds it as given."
        ),
        "| what | value |",
        "|---|---|",
        f"| knotlog | {provenance.version} |",
        f"| lock | {lock_cell} |",
        f"| command | `{command}` |",
        f"| dataset hash | `{provenance.dataset_hash}` |",
        f"| settings hash | `{provenance.settings_hash}` |",
        "",
    ]
