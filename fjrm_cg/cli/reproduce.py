"""``fjrm-cg reproduce``: the main job (README): every Section 4 run, Figs 3-12, the comparison
and claims tables, the C controller regenerated and cross-checked."""

from __future__ import annotations

import argparse
from pathlib import Path

from symbolic import ParameterError

from ..studies.reproduce import run_reproduce
from .context import Context, executor
from .parser import add_out, add_scheduler, positive_float
from .status import EXIT_FAILED, EXIT_OK



def add_arguments(p: argparse.ArgumentParser) -> None:
    add_out(p, "reproduce")
    p.add_argument("--T", type=positive_float, default=10.0, help="horizon [s] (default 10)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    p.add_argument("--no-crosscheck", action="store_true", help="skip regenerating and cross-checking the C")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    add_scheduler(p)


def run(args: argparse.Namespace, ctx: Context) -> int:
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers = {args.workers}: must be >= 1")
    with executor(args) as ex:
        info = run_reproduce(ctx.out, T=args.T, cache_dir=args.cache, crosscheck=not args.no_crosscheck,
                             workers=args.workers, reporter=ctx.reporter, executor=ex, arguments=list(ctx.argv))
    t = info.timing
    print(f"reproduce: {len(info.figures)} figures, comparison.md, claims.md, report.html in {ctx.shown(ctx.out)}; "
          f"{t.total_s:.1f} s wall (simulations {t.simulations_s:.1f} s, figures {t.figures_s:.1f} s"
          + (f", C cross-check {t.crosscheck_s:.1f} s in parallel" if t.crosscheck_s else "") + ")")
    if info.failed:
        print(f"runs that stopped early (recorded in comparison.md): {', '.join(info.failed)}")
    if info.crosscheck_passed is not None:
        differs = info.committed_differs
        committed = ("not found here (run from the repository root to compare them)" if differs is None
                     else "match" if not differs else "DIFFER: " + ", ".join(differs))
        print(f"C controller regenerated in {ctx.shown(ctx.out / 'codegen')}; cross-check "
              f"{'passed' if info.crosscheck_passed else 'FAILED'}; committed files {committed}")
        if not info.crosscheck_passed or info.committed_differs:
            return EXIT_FAILED
    return EXIT_OK
