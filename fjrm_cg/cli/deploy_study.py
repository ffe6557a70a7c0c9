"""``fjrm-cg deploy-study``: sampled-data runs over controller sample times Ts (docs/deployment.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from symbolic import HOLDS, ParameterError
from symbolic.params import MAX_STEPS

from ..studies.deploy_study import (DEFAULT_COUNTS_GRID, DEFAULT_NOISE_GRID, DEFAULT_SENSOR_SEED, DEFAULT_TS_GRID,
                            TAIL_BOUND, largest_ts_within, run_deploy_study, run_sensor_study, write_deploy_study)
from ..run.sensors import MAX_COUNTS, MAX_SEED, SENSOR_VELOCITIES
from .context import Context, add_scenario_options, controller_name, load_scenario
from .parser import add_out, bounded_int, positive_float
from .status import EXIT_OK


#: --Ts values at most: each sample time is a sampled-data run per hold, most with a library
#: of their own to compile (seconds each), and a row each in the tables and figures.
MAX_TS = 100
#: --counts and --noise values at most: each is a run per (delay, velocity) and a table row.
MAX_SENSOR_VALUES = 64


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scenario_options(p)
    add_out(p, "deploy-study")
    p.add_argument("--Ts", type=positive_float, nargs="+", default=None,
                   help=f"sample times [s] (default 1e-5 ... 2e-3; at most {MAX_TS} of them)")
    p.add_argument("--hold", nargs="+", default=None, choices=list(HOLDS),
                   help="update input models to compare (default: all the controller offers)")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder")
    g = p.add_argument_group("sensors and timing (docs/deployment.md)")
    g.add_argument("--no-sensors", action="store_true", help="skip the sensor study")
    g.add_argument("--sensor-Ts", type=positive_float, default=None,
                   help="sample time of the sensor study [s] (default: the scenario's Ts)")
    g.add_argument("--counts", type=bounded_int(1, MAX_COUNTS), nargs="+", default=None,
                   help=f"encoder counts per revolution, both sides (default 2^24 ... 2^4; at most "
                        f"{MAX_SENSOR_VALUES} of them)")
    g.add_argument("--noise", type=positive_float, nargs="+", default=None,
                   help=f"standard deviations of the noise on q and qm [rad] (default "
                        f"{DEFAULT_NOISE_GRID[0]:g} ... {DEFAULT_NOISE_GRID[-1]:g}; at most {MAX_SENSOR_VALUES})")
    g.add_argument("--delay", type=int, nargs="+", default=[0, 1], choices=[0, 1],
                   help="computation delays to study [samples] (default 0 1)")
    g.add_argument("--velocity", nargs="+", default=list(SENSOR_VELOCITIES), choices=list(SENSOR_VELOCITIES),
                   help="velocities: the plant's (measured) or differenced positions (default both)")
    g.add_argument("--seed", type=bounded_int(0, MAX_SEED), default=DEFAULT_SENSOR_SEED,
                   help=f"noise seed (default {DEFAULT_SENSOR_SEED})")


def run(args: argparse.Namespace, ctx: Context) -> int:
    if args.Ts and len(args.Ts) > MAX_TS:
        raise ParameterError(f"--Ts: {len(args.Ts):,} sample times, at most {MAX_TS} allowed")
    for option, values in (("--counts", args.counts), ("--noise", args.noise)):
        if values and len(values) > MAX_SENSOR_VALUES:
            raise ParameterError(f"{option}: {len(values):,} values, at most {MAX_SENSOR_VALUES} allowed")
    scenario = load_scenario(args)
    grid = tuple(args.Ts) if args.Ts else DEFAULT_TS_GRID
    name = controller_name(args, scenario)
    sensor_Ts = args.sensor_Ts if args.sensor_Ts is not None else scenario.Ts
    if not args.no_sensors and not (sensor_Ts <= scenario.T and scenario.T / sensor_Ts <= MAX_STEPS):
        raise ParameterError(f"--sensor-Ts: {sensor_Ts:g} s over T = {scenario.T:g} s: must be <= T and give at "
                             f"most {MAX_STEPS:.0e} samples")
    rows = run_deploy_study(scenario, Ts_grid=grid, holds=args.hold, cache_dir=args.cache, controller=name,
                            reporter=ctx.reporter)
    sensors = None
    if not args.no_sensors:
        sensors = run_sensor_study(
            scenario, Ts=sensor_Ts, counts_grid=tuple(args.counts or DEFAULT_COUNTS_GRID),
            noise_grid=tuple(args.noise or DEFAULT_NOISE_GRID), delays=args.delay, velocities=args.velocity,
            seed=args.seed, cache_dir=args.cache, controller=name, reporter=ctx.reporter)
    paths = write_deploy_study(rows, ctx.out, scenario=scenario, controller=name, sensors=sensors)
    for h in sorted({r.hold for r in rows}):
        best = largest_ts_within(rows, h)
        print(f"deploy-study {h}: largest Ts with tail max |e| <= 1e-4 rad (and at every smaller Ts): "
              f"{'none' if best is None else f'{best:g} s'}")
    if sensors is not None:
        none = lambda v, f: "none of the grid" if v is None else format(v, f)  # noqa: E731
        for d, v in sensors.modes:
            print(f"deploy-study sensors, Ts = {sensors.Ts:g} s, delay {d}, {v} velocities: coarsest encoder "
                  f"{none(sensors.coarsest(d, v), ',')} counts/rev and largest noise {none(sensors.largest(d, v), 'g')} "
                  f"rad with the tail below ka ({none(sensors.coarsest(d, v, bound=True), ',')} and "
                  f"{none(sensors.largest(d, v, bound=True), 'g')} for tail max |e| <= {TAIL_BOUND:g} rad)")
    print(f"wrote {', '.join(str(ctx.shown(p)) for p in paths)}")
    return EXIT_OK
