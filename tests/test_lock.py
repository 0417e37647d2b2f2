"""The lock (lock/constraints.txt, lock/build-constraints.txt) against pyproject.toml:
every requirement pinned within its range, and nothing pinned that no requirement needs."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata

import pytest
from knotlog_runner import REPO
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

INSTALLER = {"pip", "setuptools"}  # in every environment pip makes, needed or not


def pins(name: str) -> dict[str, str]:
    """canonical name -> version of a lock file's `name==version` lines."""
    found = {}
    for line in (REPO / "lock" / name).read_text().splitlines():
        text = line.split("#")[0].strip()
        if text:
            package, _, version = text.partition("==")
            assert version, f"lock/{name}: {line!r} is not name==version"
            found[canonicalize_name(package)] = version
    return found


def setup_extras() -> list[str]:
    """The extras `.ci/setup` installs (`-e ".[dev,ray]"`)."""
    found = re.search(r'-e "\.\[([a-z,]+)\]"', (REPO / ".ci" / "setup").read_text())
    assert found, ".ci/setup installs the project with no extras"
    return found[1].split(",")


def project_requirements() -> list[Requirement]:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    texts = list(project["dependencies"])
    for extra in setup_extras():
        texts += project["optional-dependencies"][extra]
    return [Requirement(text) for text in texts]


def applies(requirement: Requirement, extras: frozenset[str]) -> bool:
    marker = requirement.marker
    return marker is None or any(marker.evaluate({"extra": e}) for e in ("", *extras))


def test_the_lock_pins_every_requirement_of_pyproject_within_its_range() -> None:
    lock = pins("constraints.txt")
    for requirement in project_requirements():
        name = canonicalize_name(requirement.name)
        assert name in lock, f"pyproject.toml requires {requirement}; the lock lacks it"
        assert requirement.specifier.contains(lock[name], prereleases=True), (
            f"the lock pins {name} {lock[name]}, outside pyproject.toml's {requirement}"
        )
    assert "knotlog" not in lock


def test_the_build_lock_pins_what_pyproject_builds_with_within_its_range() -> None:
    lock = pins("build-constraints.txt")
    build = tomllib.loads((REPO / "pyproject.toml").read_text())["build-system"]["requires"]
    for requirement in map(Requirement, build):
        name = canonicalize_name(requirement.name)
        assert name in lock and requirement.specifier.contains(lock[name]), requirement


def test_the_lock_holds_the_requirements_and_theirs_and_nothing_else() -> None:
    """The closure of pyproject.toml's requirements over the installed packages' own
    requirements; meaningful only where the lock is installed (`bash .ci/setup`)."""
    lock = pins("constraints.txt")
    installed = {canonicalize_name(d.metadata["Name"]): d for d in metadata.distributions()}
    if any(name in installed and installed[name].version != v for name, v in lock.items()):
        pytest.skip("this environment is not the lock's (KNOTLOG_UNLOCKED, or not set up)")
    seen: set[tuple[str, frozenset[str]]] = set()  # (package, extras asked of it)
    todo = [(r, frozenset[str]()) for r in project_requirements()]  # with the asker's extras
    while todo:
        requirement, asker_extras = todo.pop()
        key = (canonicalize_name(requirement.name), frozenset(requirement.extras))
        if not applies(requirement, asker_extras) or key in seen:
            continue
        seen.add(key)
        assert key[0] in installed, f"{requirement} is needed but not installed"
        todo += [(Requirement(text), key[1]) for text in installed[key[0]].requires or ()]
    needed = {name for name, _ in seen}
    assert sorted(needed - lock.keys()) == [], "needed, but not pinned"
    assert sorted(lock.keys() - needed - INSTALLER) == [], "pinned, but nothing needs them"
