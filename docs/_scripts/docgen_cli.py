"""The CLI reference page, from the parser."""

from __future__ import annotations

import os

from docgen_common import OUT, _write


def gen_cli() -> None:
    """Every subcommand's ``--help``, from ``dexbench.cli.build_parser()``."""
    import argparse

    from dexbench.cli import build_parser

    os.environ["COLUMNS"] = "100"
    parts = ["Generated from `dexbench.cli.build_parser()`; the same text as `dexbench <command> --help`.\n"]

    def walk(parser: argparse.ArgumentParser, path: list[str], level: int) -> None:
        title = " ".join(path)
        parts.append(f"{'#' * level} `{title}`\n\n```text\n{parser.format_help().rstrip()}\n```\n")
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, [*path, name], min(level + 1, 4))

    walk(build_parser(), ["dexbench"], 2)
    _write(OUT / "cli.md", "\n".join(parts))
