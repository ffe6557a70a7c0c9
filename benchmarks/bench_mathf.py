"""Benchmark: the error of the float module's own sinf, cosf, expf, expm1f (issue 23 item 2).

Usage::

    python benchmarks/bench_mathf.py [--record] [--stride 1]

Every float of each function's range, in C (codegen/harness.py ``mathf_ulp``, gcc -O2, no
fast math), against the C library's double function: the largest error in ulp of the exact
result, where, and the share correctly rounded.  The ranges: sinf and cosf every |x| < 2^24
(beyond it the functions return NaN), measured for x >= 0 (sinf is odd and cosf even by
construction: the sign is applied exactly); expf from below its underflow to 0 (-104) to its
overflow (88.73); expm1f from -18 (where it is -1) to its overflow.  --stride n measures every
n-th float only (a quick look; the recorded run is exhaustive).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from codegen.harness import mathf_ulp  # noqa: E402

from benchmarks.record import Recorder, add_record_option  # noqa: E402

#: (function, lo, hi): each a range of one sign, every float in it.
RANGES = (("sin", 0.0, 16777215.0), ("cos", 0.0, 16777215.0), ("exp", -0.0, -104.0), ("exp", 0.0, 89.0),
          ("expm1", -0.0, -18.0), ("expm1", 0.0, 89.0))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_record_option(parser)
    parser.add_argument("--stride", type=int, default=1, help="every n-th float (default 1: every float)")
    args = parser.parse_args()
    rec = Recorder("mathf", record=args.record)
    rows = [mathf_ulp(name, lo, hi, args.stride) for name, lo, hi in RANGES]
    print("| function | range | floats | max error [ulp] | at x | correctly rounded |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r.function}f | [{min(r.lo, r.hi):g}, {max(r.lo, r.hi):g}] | {r.count:,} | {r.max_ulp:.3f} | "
              f"{r.worst_x:.9g} | {100 * r.correctly_rounded / r.count:.2f}% |")
    for r in rows:
        rec.emit(asdict(r))
    rec.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
