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
from skidsteer.env.vector import BoomLiftVectorEnv
from skidsteer.run.batch import simulate_batch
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


def vector_episode(venv) -> int:
    venv.reset(seed=0, options={"scenario": "lower-fast"})
    steps, done = 0, False
    a = np.full((venv.num_envs, 1), -0.5)
    while not done:
        *_, truncated, _ = venv.step(a)
        steps += 1
        done = bool(truncated.all())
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
    n_vec = 16
    venv = BoomLiftVectorEnv(n_vec, scenarios=["lower-fast"], payloads_kg=[0.0])
    cases[f"simulate_batch of {n_vec}, built-in baseline, one thread"] = lambda: simulate_batch(
        "lower-fast", [0.0] * n_vec, real, threads=1
    )
    cases[f"BoomLiftVectorEnv of {n_vec}, one episode"] = lambda: vector_episode(venv)
    walls = {k: best(fn, args.repeat) for k, fn in cases.items()}
    bare = walls["simulate, built-in baseline"]
    print(f"lower-fast 0 kg, {steps} control samples (3 s simulated)")
    print("| run | wall s | steps/s | real-time factor | / bare run |")
    print("| --- | --- | --- | --- | --- |")
    for k, w in walls.items():
        n = n_vec if str(n_vec) in k else 1
        ref = walls[f"simulate_batch of {n_vec}, built-in baseline, one thread"] if n > 1 else bare
        print(f"| {k} | {w:.3f} | {n * steps / w:,.0f} | {3.0 * n / w:.0f} x | {w / ref:.2f} |")
    print("(steps/s and the real-time factor count every machine; the batch rows are against")
    print(" the batch of the built-in baseline)")
    env.close()
    venv.close()


if __name__ == "__main__":
    main()
