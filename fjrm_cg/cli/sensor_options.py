"""The options of the sampled-data loop and its sensors, shared by ``simulate`` and ``tune``
(docs/deployment.md "Sensors and timing"): ``--sampled`` (or ``--continuous``), ``--counts``,
``--noise``, ``--delay``, ``--velocity``, ``--sensor-seed``."""

from __future__ import annotations

import argparse

from symbolic import ParameterError, SensorParams

from ..run.sensors import MAX_COUNTS, MAX_SEED, SENSOR_VELOCITIES, SensorModel
from .parser import bounded_int, positive_float

__all__ = ["add_sensor_options", "sampled_loop", "sensor_model"]


def add_sensor_options(p: argparse.ArgumentParser, *, default: str, variants: bool = False) -> None:
    """The group of the loop a run happens in; ``default`` says in the help which loop runs
    without ``--sampled``/``--continuous``; ``variants`` adds ``--sensor-variants`` (tune)."""
    g = p.add_argument_group("the loop and its sensors (docs/deployment.md \"Sensors and timing\")")
    loop = g.add_mutually_exclusive_group()
    loop.add_argument("--sampled", dest="sampled", action="store_const", const=True, default=None,
                      help="the sampled-data loop at the scenario's Ts, as the generated C runs (default: "
                           f"{default})")
    loop.add_argument("--continuous", dest="sampled", action="store_const", const=False,
                      help="the continuous closed loop (RK4 at dt)")
    g.add_argument("--counts", type=bounded_int(1, MAX_COUNTS), default=None,
                   help="with --sampled: encoder counts per revolution, link and motor side, every joint (default "
                        "the scenario's [sensors] counts_link, counts_motor)")
    g.add_argument("--noise", type=positive_float, default=None,
                   help="with --sampled: white position noise, standard deviation [rad], both sides")
    g.add_argument("--delay", type=int, choices=[0, 1], default=0,
                   help="with --sampled: computation delay in samples (default 0)")
    g.add_argument("--velocity", choices=list(SENSOR_VELOCITIES), default=None,
                   help="with --sampled: the velocities the controller gets, measured or differenced from the "
                        "positions (default the scenario's [sensors] velocity, measured unless it says otherwise)")
    g.add_argument("--sensor-seed", type=bounded_int(0, MAX_SEED), default=0,
                   help="with --sampled: seed of the noise (default 0)")
    if variants:
        g.add_argument("--sensor-variants", action="store_true",
                       help="with --sampled: also run every candidate with the sensors changed one at a time "
                            "(counts 2 bits coarser and finer, the other delay, the other velocity mode, no "
                            "noise); the score is the worst run")


def sampled_loop(args: argparse.Namespace, default: bool) -> bool:
    """Whether the run is the sampled-data loop: the option given, else ``default``."""
    return default if args.sampled is None else bool(args.sampled)


def sensor_model(args: argparse.Namespace, n: int, command: str, *, sampled: bool,
                 declared: SensorParams | None = None) -> SensorModel | None:
    """The sensors of the options (None: ideal), where an option is not given those the
    scenario's ``[sensors]`` (``declared``) states: its encoder counts and velocity mode; a
    sensor option without the sampled loop is one ParameterError naming it (exit 2)."""
    given = [f"--{name}" for name, value, default in (("counts", args.counts, None), ("noise", args.noise, None),
                                                      ("delay", args.delay, 0), ("velocity", args.velocity, None),
                                                      ("sensor-seed", args.sensor_seed, 0)) if value != default]
    if not sampled:
        if given:
            raise ParameterError(f"{command}: {', '.join(given)} describe the sensors of the sampled-data loop; add "
                                 "--sampled")
        return None
    declared = declared if declared is not None else SensorParams()
    counts_q = (args.counts,) * n if args.counts is not None else declared.counts_link
    counts_qm = (args.counts,) * n if args.counts is not None else declared.counts_motor
    velocity = args.velocity if args.velocity is not None else declared.velocity
    sensors = SensorModel(counts_q=counts_q, counts_qm=counts_qm, noise_q=args.noise or 0.0,
                          noise_qm=args.noise or 0.0, delay=args.delay, velocity=velocity, seed=args.sensor_seed)
    return None if sensors.ideal else sensors
