"""Every CLI subcommand's options and defaults equal its capabilities' declarations."""

from __future__ import annotations

import argparse

import pytest

from stelaevis import registry
from stelaevis.cli import build_parser


def _subparser(parser: argparse.ArgumentParser, path: str) -> argparse.ArgumentParser:
    for word in path.split():
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[word]
    return parser


def _serving(cap):
    """The capabilities sharing ``cap``'s subcommand."""
    return [c for c in registry.capabilities("cli") if c.cli == cap.cli]


@pytest.mark.parametrize("cap", registry.capabilities("cli"), ids=lambda c: c.name)
def test_cli_options_follow_the_declaration(cap):
    sub = _subparser(build_parser(), cap.cli)
    actions = {a.dest: a for a in sub._actions}
    for p in cap.cli_params:
        action = actions.get(p.name)
        assert action is not None, f"stelaevis {cap.cli} has no option for {p.name}"
        assert p.cli_flag in action.option_strings
        shared = [c.param(p.name).default for c in _serving(cap) if p.name in
                  {q.name for q in c.cli_params}]
        if p.required or any(d != shared[0] for d in shared):
            assert action.default is None      # the function's own default applies
        else:
            assert action.default == p.default, (p.name, action.default, p.default)
        if p.type == "choice":
            assert set(p.choices) <= set(action.choices)
        if p.type == "bool":
            assert action.const is (not p.default)
        if p.unit and p.type != "bool":
            assert p.unit in action.help


def test_every_capability_command_exists():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command in registry.cli_commands():
        assert command in sub.choices


def test_samples_exact_and_shared_defaults():
    from stelaevis.cli._common import arguments

    parser = build_parser()
    args = parser.parse_args(["ao", "x.ply", "-o", "y.ply", "--samples", "exact"])
    assert arguments(args, "ambient_occlusion")["samples"] is None
    args = parser.parse_args(["curvature", "x.ply", "-o", "y.ply"])
    assert arguments(args, "curvature")["method"] == "quadric"
    assert arguments(args, "curvature_coloring")["method"] == "cubic"
    args = parser.parse_args(["axis", "x.ply", "-o", "y.ply", "--no-refine"])
    assert arguments(args, "sherd_axis")["refine"] is False
