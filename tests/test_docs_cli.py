"""docs/cli.md and the README's command list against the parser `knotlog` runs: every
command, and every option and argument of each, documented, and nothing documented that
the parser lacks."""

from __future__ import annotations

import argparse
import re

from knotlog_runner import REPO

from knotlog import cli


def commands() -> dict[str, argparse.ArgumentParser]:
    (sub,) = (a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def parser_names(parser: argparse.ArgumentParser) -> set[str]:
    """Long options (`--db`) and positional metavars (`EPISODE`), less --help."""
    names = set()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if action.option_strings:
            names.update(o for o in action.option_strings if o.startswith("--"))
        else:
            names.add(str(action.metavar or action.dest))
    return names


def sections() -> dict[str, str]:
    """Command name -> the text of its `## knotlog <name>` section of docs/cli.md."""
    text = (REPO / "docs" / "cli.md").read_text()
    parts = re.split(r"^## `knotlog ([\w-]+)`$", text, flags=re.M)
    return {
        name: body.split("\n## ")[0] for name, body in zip(parts[1::2], parts[2::2], strict=True)
    }


def documented_names(section: str) -> set[str]:
    """What the first cell of each row of a section's option table names."""
    names = set()
    for line in section.splitlines():
        if line.startswith("| `"):
            first = line.split(" | ")[0]
            names.update(re.findall(r"`(--[A-Za-z][A-Za-z-]*|[A-Z]+)\b", first))
    return names


def test_the_cli_page_has_one_section_per_command_in_the_parsers_order() -> None:
    assert list(sections()) == list(commands())


def test_the_cli_page_documents_every_option_of_every_command_and_no_other() -> None:
    pages = sections()
    for name, parser in commands().items():
        assert documented_names(pages[name]) == parser_names(parser), name


def test_the_cli_pages_usage_lines_name_every_option() -> None:
    pages = sections()
    for name, parser in commands().items():
        usage = pages[name].split("```")[1]
        assert usage.split()[:2] == ["knotlog", name]
        for option in parser_names(parser):
            assert option in usage, (name, option)


def test_the_readme_lists_every_command_once() -> None:
    readme = (REPO / "README.md").read_text()
    listed = re.findall(r"^\| `knotlog ([\w-]+)", readme, flags=re.M)
    assert listed == list(commands())


def test_the_feature_set_options_name_every_registered_kind() -> None:
    """docs/cli.md's rows for `features --kind` and `evaluate --features` list the kinds by
    hand: a kind added to the registry must be added there too."""
    from knotlog.analysis import feature_kinds

    text = (REPO / "docs" / "cli.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith(("| `--kind", "| `--features S"))]
    assert len(rows) == 2
    for row in rows:
        listed = re.findall(r"`(\w+)`", row.split("|")[3])
        assert listed == list(feature_kinds.names()), row
