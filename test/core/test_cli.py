"""The radarsfd command: every registered subcommand is a module with add_arguments and run, and parses."""

from __future__ import annotations

import importlib

import pytest

from radarsfd_core.cli import COMMAND_GROUPS, SUBCOMMANDS, main


@pytest.mark.parametrize("name", sorted(SUBCOMMANDS))
def test_every_subcommand_parses_its_help(name, capsys):
    module = importlib.import_module(SUBCOMMANDS[name][0])
    assert callable(module.add_arguments) and callable(module.run)
    with pytest.raises(SystemExit) as done:
        main([name, "--help"])
    assert done.value.code == 0
    assert f"radarsfd {name}" in capsys.readouterr().out



def test_help_lists_every_subcommand_once_under_its_group(capsys):
    """``radarsfd --help`` groups the commands by what a person is doing; none is missing or listed twice."""
    grouped = [name for _, names in COMMAND_GROUPS for name in names]
    assert sorted(grouped) == sorted(SUBCOMMANDS)
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    starts = [out.index(f"\n{title}:\n") for title, _ in COMMAND_GROUPS]
    assert starts == sorted(starts)
    for (title, names), start, end in zip(COMMAND_GROUPS, starts, starts[1:] + [len(out)]):
        block = out[start:end]
        for name in names:
            assert f"\n  {name} " in block, f"{name} is not listed under {title!r}"
