"""What a design map costs: a 40 x 10 grid (400 runs of the 3 s lower-fast) in this process and
on a local Dask cluster, against the batch floor.

    python benchmarks/bench_map.py                       # baseline controller, everything
    python benchmarks/bench_map.py --controller predictive --skip-dask

Rows:

1. the map here: ``skidsteer.studies.design_map.run_map`` on a fresh table (10 batches of 40
   payloads,
   one per speed, each on simulate_batch's threads), wall time and machine-steps/s (runs x
   plant steps / wall);
2. the floor: MuJoCo alone stepping a fleet of 40 machines for the run's steps, no callbacks,
   no Python between steps (``fleet_bare_s`` of benchmarks/bench_speed.py), one thread, as
   machine-steps/s; the map's rate as a share of it;
3. resuming the finished map (every cell in the table: read, check, rewrite);
4. the same map on ``distributed.LocalCluster`` (2 single-threaded worker processes), the
   cluster's start-up apart, then once more on the warm workers; its table must equal the
   local one byte for byte.

Not a test: nothing is asserted but the equality of the two tables.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_speed import fleet_bare_s  # noqa: E402

from skidsteer.run.batch import simulate_batch  # noqa: E402
from skidsteer.run.scenarios import resolve  # noqa: E402
from skidsteer.studies import design_map as dm  # noqa: E402

SCENARIO = "lower-fast"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", choices=("baseline", "predictive"), default="baseline")
    ap.add_argument("--payloads", type=int, default=40, help="payloads 0, 20, ... kg")
    ap.add_argument("--speeds", type=int, default=10, help="speeds 0.1, 0.2, ... 1")
    ap.add_argument("--skip-dask", action="store_true")
    args = ap.parse_args()

    sc = resolve(SCENARIO)
    spec = dm.MapSpec(
        sc,
        tuple(20.0 * i for i in range(args.payloads)),
        tuple(dm.parse_grid(f"0.1:{0.1 * args.speeds:.1f}:0.1", "--speed")),
        controllers=(args.controller,),
    )
    cells = len(spec.cells())
    from skidsteer.run.params import RunParams

    steps = int(round(sc.duration_s / RunParams().simulation.timestep_s))  # per run
    simulate_batch(SCENARIO, [0.0] * 4)  # compile and cache before timing
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        local = Path(tmp) / "local.csv"
        t0 = time.perf_counter()
        dm.run_map(spec, local)
        wall = time.perf_counter() - t0
        rate = cells * steps / wall
        rows.append((f"map {args.payloads} x {args.speeds} here ({cells} runs)", f"{wall:.1f} s"))
        rows.append(("   machine-steps/s", f"{rate:.3g}"))
        floor_s = fleet_bare_s(list(spec.payloads_kg), steps)
        floor = args.payloads * steps / floor_s
        rows.append((f"floor: MuJoCo alone, {args.payloads} machines, one thread", f"{floor:.3g}"))
        rows.append(("   map / floor", f"{rate / floor:.2f}"))
        t0 = time.perf_counter()
        again = dm.run_map(spec, local)
        rows.append(
            (
                f"resume the finished map ({again.skipped} cells skipped)",
                f"{1e3 * (time.perf_counter() - t0):.0f} ms",
            )
        )
        if not args.skip_dask:
            remote = Path(tmp) / "dask.csv"
            t0 = time.perf_counter()
            with dm.open_executor("dask", 2) as ex:
                up = time.perf_counter() - t0
                t1 = time.perf_counter()
                dm.run_map(spec, remote, executor=ex)
                dwall = time.perf_counter() - t1
                # again on the warm workers (imports, compiled kernels and fleets cached)
                t1 = time.perf_counter()
                dm.run_map(spec, Path(tmp) / "dask-warm.csv", executor=ex)
                warm = time.perf_counter() - t1
            rows.append(("local Dask cluster, 2 workers: start-up", f"{up:.1f} s"))
            rows.append(("   map", f"{dwall:.1f} s"))
            rows.append(
                (
                    "   machine-steps/s, / floor",
                    f"{cells * steps / dwall:.3g}, {cells * steps / dwall / floor:.2f}",
                )
            )
            same = remote.read_bytes() == local.read_bytes()
            rows.append(("   the same map again on the warm workers", f"{warm:.1f} s"))
            rows.append(
                (
                    "   machine-steps/s, / floor (warm)",
                    f"{cells * steps / warm:.3g}, {cells * steps / warm / floor:.2f}",
                )
            )
            rows.append(("   table equals the local one", str(same)))
            if not same:
                print("\n".join(f"{a:<58} {b}" for a, b in rows))
                return 1
        result = dm.read_table(local)[0]
    osc = int(np.sum([r["oscillating"] for r in result]))
    rows.append(("oscillating cells", f"{osc} of {cells}"))
    print(f"{args.controller} controller, {SCENARIO}, {steps} steps per run")
    print("\n".join(f"{a:<58} {b}" for a, b in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
