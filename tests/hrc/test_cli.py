"""The ``hrc`` parser tree: every option and positional of every command says what it is."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

from hrc.cli import build_parser


def _actions(parser: argparse.ArgumentParser, path: str) -> Iterator[tuple[str, argparse.Action]]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _actions(child, f"{path} {name}")
        elif not isinstance(action, argparse._HelpAction):
            yield path, action


def test_every_option_of_every_command_has_a_help_string() -> None:
    actions = list(_actions(build_parser(), "hrc"))
    assert len({path for path, _ in actions}) > 20  # the walk reached the sub-commands
    missing = [
        f"{path} {'/'.join(a.option_strings) or a.dest}"
        for path, a in actions
        if not a.help or a.help == argparse.SUPPRESS
    ]
    assert missing == []


def test_the_walk_finds_an_option_without_help() -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers().add_parser("x")
    sub.add_argument("--quiet", action="store_true")
    assert [(p, a.dest) for p, a in _actions(parser, "hrc") if not a.help] == [("hrc x", "quiet")]
