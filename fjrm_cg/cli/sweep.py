"""``fjrm-cg sweep``: Monte Carlo over plant uncertainty (docs/study.md "Sweep")."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..controllers import CONTROLLER_NAMES
from ..studies.sweep import run_sweep, write_sweep
from .context import Context, add_scenario_options, executor, load_scenario
from .parser import add_out, add_scheduler, bounded_int
from .status import EXIT_OK


#: --n at most: a sweep runs about 10 plants per second on 2 cores at T = 10 s
#: (docs/performance.md "sweep") and keeps one row per plant, so 100,000 is about 3 hours.
MAX_PLANTS = 100_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_options(p, controller=False)
    p.add_argument("--controller", default=None,
                   help=f"controller name(s), comma-separated, or 'all' ({', '.join(CONTROLLER_NAMES)}; "
                        "default: the scenario's)")
    p.add_argument("--n", type=bounded_int(1, MAX_PLANTS), required=True,
                   help=f"number of uncertain plants (1 to {MAX_PLANTS:,})")
    p.add_argument("--seed", type=int, required=True, help="random seed (>= 0)")
    add_out(p, "sweep")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    add_scheduler(p)


def run(args: argparse.Namespace, ctx: Context) -> int:
    scenario = load_scenario(args)
    text = args.controller if args.controller is not None else scenario.controller
    names = list(CONTROLLER_NAMES) if text.strip().lower() == "all" else [c for c in text.split(",") if c.strip()]
    with executor(args) as ex:
        rows = run_sweep(names, args.n, args.seed, T=scenario.T, cache_dir=args.cache, base=scenario,
                         reporter=ctx.reporter, executor=ex)
    paths = write_sweep(rows, ctx.out, n=args.n, seed=args.seed, T=scenario.T, scenario=scenario)
    print((ctx.out / "sweep.md").read_text())
    print(f"wrote {', '.join(str(ctx.shown(p)) for p in paths)}")
    return EXIT_OK
