"""``omnispin bench NAME``: run a registered benchmark and print its measurements as JSON."""

from __future__ import annotations

import argparse
import importlib
import sys
import time

from omnispin.toolbox.bench import BENCHMARKS
from omnispin.toolbox.cli.main import json_text

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``bench`` command."""
    parser = subparsers.add_parser(
        "bench", help="run a benchmark", description="Run a benchmark and print JSON."
    )
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="benchmark to run")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument(
        "--json", action="store_true", help="print the JSON on one line (it is JSON either way)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark ``args.name``."""
    module, function = BENCHMARKS[args.name].split(":")
    mode = "quick" if args.quick else "full"
    print(f"omnispin bench {args.name} ({mode}): running", file=sys.stderr, flush=True)
    start = time.perf_counter()
    result = getattr(importlib.import_module(module), function)(quick=args.quick)
    print(f"omnispin bench {args.name}: done in {time.perf_counter() - start:.0f} s",
          file=sys.stderr)  # fmt: skip
    print(json_text(result, None if args.json else 2))
    return 0
