"""rover-mj ... --help: each default stated once, in words, for every command."""

from __future__ import annotations

import argparse
import re

from rover_mj.cli import build_parser


def parsers(parser=None, name="rover-mj"):
    """(name, parser) of the command line and of each of its commands, nested ones too."""
    parser = parser or build_parser()
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, p in action.choices.items():
                yield from parsers(p, f"{name} {sub}")


def option_helps(parser):
    """The help of each option as --help prints it, on one line."""
    for block in re.split(r"\n(?=  -)", parser.format_help().split("options:", 1)[-1]):
        yield " ".join(block.split())


def test_every_help_states_each_default_once_and_no_meaningless_one():
    seen = 0
    for name, parser in parsers():
        for text in option_helps(parser):
            seen += 1
            assert not re.search(r"\(default: (None|False|True|\[\])\)", text), (name, text)
            assert text.count("(default") <= 1, (name, text)
    assert seen > 200


def test_the_help_of_pomdp_solve():
    p = dict(parsers())["rover-mj pomdp solve"]
    helps = list(option_helps(p))
    assert "--json print one JSON object with the figures as the last line" in helps
    assert ("-o OUT.policy, --out OUT.policy where to write the policy (default: MODEL with "
            ".policy)") in helps
    assert "--precision PRECISION target gap at the start belief (default: 0.001)" in helps
    assert "--timeout S stop after S seconds even if the gap is larger (default: 300)" in helps
    # A default already given as "(X)" is not given again.
    train = list(option_helps(dict(parsers())["rover-mj train"]))
    assert "--seed SEED seed of the whole run (0)" in train
