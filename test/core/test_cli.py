"""The radarsfd command: every registered subcommand is a module with add_arguments and run, and parses."""

from __future__ import annotations

import importlib

import pytest

from radarsfd_core.cli import SUBCOMMANDS, main


@pytest.mark.parametrize("name", sorted(SUBCOMMANDS))
def test_every_subcommand_parses_its_help(name, capsys):
    module = importlib.import_module(SUBCOMMANDS[name][0])
    assert callable(module.add_arguments) and callable(module.run)
    with pytest.raises(SystemExit) as done:
        main([name, "--help"])
    assert done.value.code == 0
    assert f"radarsfd {name}" in capsys.readouterr().out

