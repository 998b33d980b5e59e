"""``uavap reproduce``: the paper's figures and checks (:mod:`uavap.reproduce` loads here only)."""

from __future__ import annotations

import argparse

from uavap.commands.common import EXIT_FAILURE, EXIT_OK


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Reproduce the paper's Figs. 3-6, the large-T properties and a summary (exit 1: a FAIL)."""
    from uavap.reproduce import reproduce  # only this command needs it

    report = reproduce(args.out, quick=args.quick, scenario=args.scenario,
                       log=None if args.quiet else _print_flush)
    return EXIT_OK if report.passed else EXIT_FAILURE


def _print_flush(line: str) -> None:
    print(line, flush=True)
