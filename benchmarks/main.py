"""``dpefe bench``: every section in order, or those named; ``--quick`` takes about a minute."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence

from .common import machine
from .peers import peers
from .planning import against_horizon, against_states, dense_against_bare_loop, replan
from .si_dpefe import si_dpefe
from .stepping import memory, rollouts, stepping, whole_episodes
from .threads import threads

SECTIONS: dict[str, Callable[[bool], list[str]]] = {
    "stepping": stepping,
    "rollouts": rollouts,
    "memory": memory,
    "episodes": whole_episodes,
    "replan": replan,
    "dense": dense_against_bare_loop,
    "horizon": against_horizon,
    "states": against_states,
    "peers": peers,
    "si-dpefe": si_dpefe,
    "threads": threads,
}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dpefe bench", description=__doc__)
    p.add_argument("--quick", action="store_true", help="fewer steps and repeats (about a minute)")
    p.add_argument("sections", nargs="*", metavar="SECTION", help=f"some of: {', '.join(SECTIONS)} (default: all)")
    return p


def main(argv: Sequence[str] | None = None, *, args: argparse.Namespace | None = None) -> int:
    args = args if args is not None else parser().parse_args(argv)
    unknown = [s for s in args.sections if s not in SECTIONS]
    if unknown:
        print(f"dpefe bench: error: unknown section {unknown[0]!r}; known: {', '.join(SECTIONS)}", file=sys.stderr)
        return 2
    print(machine())
    start = time.perf_counter()
    for name in args.sections or SECTIONS:
        for text in SECTIONS[name](args.quick):
            print(text, flush=True)
    print(f"\nbench done in {time.perf_counter() - start:.0f} s")
    return 0
