"""What `--help` shows, for the program and every command: examples that its own parser
takes, help for every option, defaults as values, and `query`'s list of the index's
tables and views."""

from __future__ import annotations

import argparse
import re
import shlex
from collections.abc import Iterator
from pathlib import Path

import pytest

from knotlog import cli
from knotlog.analysis import catalog
from knotlog.analysis.index import store, views
from knotlog.analysis.review import serving
from knotlog.recorder.settings import EpisodeSettings

# What a default printed by its Python name or repr looks like: `EpisodeSettings.noise`,
# `<function f at 0x...>`, `<... object at 0x...>`, `PosixPath('...')`. (A placeholder such
# as `<db folder>` is meant for a reader.)
REPR = re.compile(
    r"\b[A-Z][A-Za-z]+\.[a-z_]+\b|<(?:function|class|bound method|built-in|module|enum) "
    r"| at 0x[0-9a-f]+|\b[A-Z]\w*\('"
)


def parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """("knotlog", the program's parser), then ("knotlog NAME", each command's)."""
    top = cli.build_parser()
    yield "knotlog", top
    for action in top._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, parser in action.choices.items():
                yield f"knotlog {name}", parser


EVERY_PARSER = pytest.mark.parametrize(
    ("name", "parser"), list(parsers()), ids=[name for name, _ in parsers()]
)


def options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions if not isinstance(a, argparse._SubParsersAction)]


def help_of(parser: argparse.ArgumentParser) -> str:
    return parser.format_help()


def examples(help_text: str) -> list[str]:
    """The command lines of a help's `examples:` section (its comment lines left out)."""
    section = help_text.split("\nexamples:\n")[1]
    lines = [line.strip() for line in section.splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


@EVERY_PARSER
def test_every_help_ends_with_two_or_three_examples(
    name: str, parser: argparse.ArgumentParser
) -> None:
    text = help_of(parser)
    assert "\nexamples:\n" in text, name
    tail = text.split("\nexamples:\n")[1]
    assert all(line.startswith("  ") for line in tail.splitlines() if line), name
    assert 2 <= len(examples(text)) <= 3, name


@EVERY_PARSER
def test_every_example_is_taken_by_the_programs_own_parser(
    name: str, parser: argparse.ArgumentParser
) -> None:
    for line in examples(help_of(parser)):
        argv = shlex.split(line)
        assert argv[0] == "knotlog", line
        if name != "knotlog":
            assert argv[1] == name.split()[1], line
        try:
            cli.build_parser().parse_args(argv[1:])
        except SystemExit as e:
            pytest.fail(f"{line!r} does not parse (exit status {e.code})")


def test_the_examples_name_files_of_the_default_dataset_layout() -> None:
    for name, parser in parsers():
        for line in examples(help_of(parser)):
            for word in shlex.split(line):
                if "/" in word and not word.startswith("http"):
                    assert word.startswith("logs/"), (name, word)


def test_an_example_that_does_not_parse_is_caught() -> None:
    """The check above can fail: an option the parser lacks is refused."""
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(shlex.split("simulate --episodez 2"))


@EVERY_PARSER
def test_every_option_has_help_and_none_shows_a_python_name(
    name: str, parser: argparse.ArgumentParser
) -> None:
    for action in options(parser):
        shown = "/".join(action.option_strings) or action.dest
        assert action.help, (name, shown)
        assert not REPR.search(action.help), (name, shown, action.help)


@EVERY_PARSER
def test_every_option_with_a_default_says_it_in_its_help(
    name: str, parser: argparse.ArgumentParser
) -> None:
    for action in options(parser):
        if isinstance(action, argparse._HelpAction | argparse._VersionAction):
            continue
        if action.default in (None, False, []):
            continue
        assert "default" in str(action.help), (name, action.option_strings, action.help)


def test_the_episode_options_show_the_settings_defaults_as_numbers() -> None:
    settings = EpisodeSettings()
    for name in ("simulate", "record"):
        parser = dict(parsers())[f"knotlog {name}"]
        helps = {a.dest: a.help for a in parser._actions}
        assert f"(default: {settings.noise:g})" in helps["noise"]
        assert f"(default: {settings.depth_noise_m:g})" in helps["depth_noise"]
        assert f"(default: {settings.max_steps})" in helps["max_steps"]


def test_every_format_option_says_what_each_format_prints() -> None:
    for name, parser in parsers():
        for action in options(parser):
            if "--format" in action.option_strings:
                assert action.choices is not None
                for choice in action.choices:
                    assert f"{choice}:" in str(action.help), (name, choice)


def test_serves_help_says_the_address_and_ports_it_listens_on() -> None:
    parser = dict(parsers())["knotlog review"]
    by_dest = {a.dest: a for a in parser._actions}
    assert by_dest["bind"].default == serving.LOOPBACK
    text = str(by_dest["serve"].help)
    assert "--bind" in text and serving.LOOPBACK in text and "this machine only" in text
    assert "--web-port" in text and "--grpc-port" in text


def index_objects(tmp_path: Path) -> set[str]:
    """The tables and views an index holds once every command has written to it."""
    con = store.open_for_writing(tmp_path / "index.duckdb")
    try:
        for ddl in catalog.command_tables():
            con.execute(ddl)
        for statement in views.create_statements(views.EVALUATION_VIEWS):
            con.execute(statement)  # `knotlog evaluate` makes them with its tables
        rows = con.execute("SELECT table_name FROM information_schema.tables").fetchall()
    finally:
        con.close()
    return {name for (name,) in rows}


def test_query_help_lists_every_table_and_view_the_index_holds_with_one_line_each(
    tmp_path: Path,
) -> None:
    text = help_of(dict(parsers())["knotlog query"])
    listed = set(re.findall(r"^    (\w+)  +\S", text, flags=re.M))
    assert listed == index_objects(tmp_path)


def test_query_help_says_how_to_list_the_tables_and_their_columns() -> None:
    text = " ".join(help_of(dict(parsers())["knotlog query"]).split())
    assert 'knotlog query "SHOW ALL TABLES"' in text
    assert 'knotlog query "DESCRIBE steps"' in text
