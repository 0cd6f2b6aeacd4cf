"""Time the MCAP -> Rerun conversion of a 10 s run (issue 7: under 2 s).

    python benchmarks/bench_view.py                  # simulates a 10 s raise-lower cycle first
    python benchmarks/bench_view.py --mcap RUN.mcap  # or times an existing recording

Prints the simulated duration, the row counts, and the conversion time (best and median of
``--repeat`` conversions to a temporary ``.rrd``), split into reading the MCAP
(``read_recording``) and logging to Rerun, then the wall time of one conversion in a fresh
interpreter (imports of rerun and mujoco included). The 10 s scenario is a TOML file written to a
temporary directory and run through ``skidsteer run`` in a subprocess (its wall time is not
part of the figure). Not a test: nothing is asserted, the exit status is 0 unless it fails.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import rerun as rr

from skidsteer.records.recording import read_recording
from skidsteer.views.viewer import build_blueprint, log_recording, recording_to_rerun

# Raise from lowered, hold, lower fast twice: 10 s of pump-mode switching (lower-fast style).
SCENARIO_TOML = """\
name = "bench-10s"
description = "raise, lower fast, raise, lower fast: 10 s for the viewer benchmark"
payload_kg = 0.0
duration_s = 10.0
start_fraction = 0.05
joystick = [
  [0.0, 0.0], [0.3, 0.0], [0.8, 1.0], [2.6, 1.0], [2.9, 0.0], [3.2, 0.0], [3.5, -1.0],
  [4.8, -1.0], [5.1, 0.0], [5.4, 0.0], [5.9, 1.0], [7.4, 1.0], [7.7, 0.0], [8.0, 0.0],
  [8.3, -1.0], [9.5, -1.0], [9.8, 0.0],
]
"""


def make_10s_recording(directory: Path) -> Path:
    toml = directory / "bench-10s.toml"
    toml.write_text(SCENARIO_TOML, encoding="utf-8")
    out = directory / "bench-10s.mcap"
    cmd = [sys.executable, "-m", "skidsteer.cli", "run", str(toml), "--out", str(out)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mcap", type=Path, help="recording to convert (default: simulate 10 s)")
    parser.add_argument("--repeat", type=int, default=5, help="conversions to time (default 5)")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="bench_view_") as tmp:
        tmpdir = Path(tmp)
        mcap = args.mcap if args.mcap is not None else make_10s_recording(tmpdir)
        rec = read_recording(mcap)
        duration = float(rec.boom["t_s"][-1] - rec.boom["t_s"][0])
        n_obs = 0 if rec.observer is None else len(rec.observer["t_s"])
        n_tf = 0 if rec.tf is None else len(rec.tf[0])
        print(f"recording: {mcap} ({mcap.stat().st_size / 1e6:.2f} MB)")
        print(
            f"  {duration:.3f} s simulated; rows: boom {len(rec.boom['t_s'])}, "
            f"observer {n_obs}, tf {n_tf}"
        )

        totals: list[float] = []
        reads: list[float] = []
        logs: list[float] = []
        rrd = tmpdir / "bench.rrd"
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            recording_to_rerun(mcap, rrd_path=rrd)
            totals.append(time.perf_counter() - t0)
            # The same work in two parts, to show where the time goes.
            t0 = time.perf_counter()
            rec = read_recording(mcap)
            t1 = time.perf_counter()
            stream = rr.RecordingStream("skidsteer-bench", recording_id=uuid.uuid4())
            stream.save(tmpdir / "parts.rrd", default_blueprint=build_blueprint())
            log_recording(stream, rec)
            stream.flush()
            stream.disconnect()
            t2 = time.perf_counter()
            reads.append(t1 - t0)
            logs.append(t2 - t1)
        print(f"  .rrd: {rrd.stat().st_size / 1e6:.2f} MB")
        print(
            f"conversion (recording_to_rerun -> .rrd), {len(totals)} runs: best "
            f"{min(totals):.3f} s, median {statistics.median(totals):.3f} s"
        )
        print(
            f"  of which read_recording median {statistics.median(reads):.3f} s, "
            f"Rerun logging + write median {statistics.median(logs):.3f} s"
        )
        # What `skidsteer view RUN.mcap --save RUN.rrd` costs from a cold interpreter.
        code = (
            "import sys; from skidsteer.views.viewer import recording_to_rerun; "
            "recording_to_rerun(sys.argv[1], rrd_path=sys.argv[2])"
        )
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code, str(mcap), str(rrd)], check=True)
        print(
            f"cold process (python start + imports + conversion): {time.perf_counter() - t0:.3f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
