"""``fjrm-cg deploy-study``: sampled-data runs over controller sample times Ts (docs/deployment.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from symbolic import HOLDS, ParameterError

from ..deploy_study import DEFAULT_TS_GRID, largest_ts_within, run_deploy_study, write_deploy_study
from .context import Context, add_scenario_options, controller_name, load_scenario
from .parser import add_out, positive_float
from .status import EXIT_OK


#: --Ts values at most: each sample time is a sampled-data run per hold, most with a library
#: of their own to compile (seconds each), and a row each in the tables and figures.
MAX_TS = 100


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_options(p)
    add_out(p, "deploy-study")
    p.add_argument("--Ts", type=positive_float, nargs="+", default=None,
                   help=f"sample times [s] (default 1e-5 ... 2e-3; at most {MAX_TS} of them)")
    p.add_argument("--hold", nargs="+", default=None, choices=list(HOLDS),
                   help="update input models to compare (default: all the controller offers)")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder")


def run(args: argparse.Namespace, ctx: Context) -> int:
    if args.Ts and len(args.Ts) > MAX_TS:
        raise ParameterError(f"--Ts: {len(args.Ts):,} sample times, at most {MAX_TS} allowed")
    scenario = load_scenario(args)
    grid = tuple(args.Ts) if args.Ts else DEFAULT_TS_GRID
    name = controller_name(args, scenario)
    rows = run_deploy_study(scenario, Ts_grid=grid, holds=args.hold, cache_dir=args.cache, controller=name,
                            reporter=ctx.reporter)
    paths = write_deploy_study(rows, ctx.out, scenario=scenario, controller=name)
    for h in sorted({r.hold for r in rows}):
        best = largest_ts_within(rows, h)
        print(f"deploy-study {h}: largest Ts with tail max |e| <= 1e-4 rad (and at every smaller Ts): "
              f"{'none' if best is None else f'{best:g} s'}")
    print(f"wrote {', '.join(str(ctx.shown(p)) for p in paths)}")
    return EXIT_OK
