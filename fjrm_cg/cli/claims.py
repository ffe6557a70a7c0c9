"""``fjrm-cg claims``: every claim of comparisons I-VI on the paper's window, on later windows
of a longer run and over uncertain plants (docs/study.md "Claims per window")."""

from __future__ import annotations

import argparse
from pathlib import Path

from symbolic import ParameterError

from ..studies.claims import claims_document, claims_json, run_horizon_study
from ..io.outputs import write_json_atomic, write_text_atomic
from ..report.render_md import to_markdown
from .context import Context
from .parser import add_out, bounded_int, positive_float
from .status import EXIT_OK, EXIT_RUN_FAILED


#: --plants at most: each plant runs every comparison's controllers over the long horizon
#: (30 s by default, a few seconds of 2 cores each), so 10,000 is already a day's work.
MAX_PLANTS = 10_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--T", type=positive_float, default=30.0, help="horizon of the long run [s] (default 30)")
    p.add_argument("--windows", default="5-10,10-15,15-30",
                   help="comma list of start-end windows of the long run [s] (default 5-10,10-15,15-30)")
    p.add_argument("--plants", type=bounded_int(0, MAX_PLANTS), default=10,
                   help=f"uncertain plants (the sweep's sampling; 0: none; at most {MAX_PLANTS:,})")
    p.add_argument("--seed", type=int, default=7, help="seed of the plants")
    add_out(p, "claims")
    p.add_argument("--cache", type=Path, default=None, help="compile cache folder")


def _windows(text: str) -> tuple[tuple[float, float], ...]:
    windows = []
    for part in (p for p in text.split(",") if p.strip()):
        try:
            a, b = (float(v) for v in part.split("-"))
        except ValueError:
            raise ParameterError(f"--windows {text!r}: expected start-end pairs in seconds, e.g. 5-10,10-15") from None
        windows.append((a, b))
    if not windows:
        raise ParameterError("--windows: name at least one window")
    return tuple(windows)


def run(args: argparse.Namespace, ctx: Context) -> int:
    windows = _windows(args.windows)
    if args.seed < 0:
        raise ParameterError(f"--seed {args.seed}: must be >= 0")
    study = run_horizon_study(T_long=args.T, windows=windows, plants=args.plants, seed=args.seed,
                              cache_dir=args.cache, reporter=ctx.reporter)
    md = write_text_atomic(ctx.out / "claims_windows.md", to_markdown(claims_document(study)))
    js = write_json_atomic(ctx.out / "claims_windows.json", claims_json(study))
    for (comp, claim), v in study.verdicts.items():
        s, n = study.plants[(comp, claim)]
        print(f"{comp:>4}  {claim[:70]:<70}  " + " ".join(f"{'yes' if x else ('no' if x is False else '-'):>3}" for x in v)
              + f"  plants {s}/{n}")
    print(f"columns: {'; '.join(study.columns)}")
    print(f"wrote {ctx.shown(md)}, {ctx.shown(js)}")
    return EXIT_OK if not study.failed else EXIT_RUN_FAILED
