"""The Gymnasium environment's steps per second against a bare run (docs/controllers.md).

    python benchmarks/bench_env.py [--repeat 3]

One episode of lower-fast at 0 kg (600 steps of 5 ms, realistic sensors) with the joystick's
feed-forward as the action, through ``BoomLiftEnv`` (observation, reward from the truth, the
run assembled at the end), against ``simulate()`` of the same scenario with the built-in
baseline and with the baseline through the controller interface. Best of ``--repeat`` after
a warm-up; the ratios are of one run of this script.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from skidsteer.env.boom_lift import BoomLiftEnv
from skidsteer.run.controller import BaselineController
from skidsteer.run.sensors import sensor_overrides
from skidsteer.run.simulation import simulate


def episode(env: BoomLiftEnv) -> int:
    env.reset(seed=0, options={"scenario": "lower-fast", "payload_kg": 0.0})
    u, steps, done = env.unwrapped, 0, False
    while not done:
        a = u.inputs.feedforward_m3 / u.setup.displacement_max_m3
        _, _, terminated, truncated, _ = env.step(np.asarray(a))
        steps += 1
        done = terminated or truncated
    return steps


def best(fn, repeat: int) -> float:
    fn()
    out = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    real = sensor_overrides("realistic")
    env = BoomLiftEnv(scenarios=["lower-fast"], payloads_kg=[0.0])
    steps = episode(env)
    cases = {
        "simulate, built-in baseline": lambda: simulate("lower-fast", 0.0, real),
        "simulate, baseline through the interface": lambda: simulate(
            "lower-fast", 0.0, real, controller=BaselineController()
        ),
        "BoomLiftEnv episode": lambda: episode(env),
    }
    walls = {k: best(fn, args.repeat) for k, fn in cases.items()}
    bare = walls["simulate, built-in baseline"]
    print(f"lower-fast 0 kg, {steps} control samples (3 s simulated)")
    print("| run | wall s | steps/s | real-time factor | / bare run |")
    print("| --- | --- | --- | --- | --- |")
    for k, w in walls.items():
        print(f"| {k} | {w:.3f} | {steps / w:,.0f} | {3.0 / w:.0f} x | {w / bare:.2f} |")
    env.close()


if __name__ == "__main__":
    main()
