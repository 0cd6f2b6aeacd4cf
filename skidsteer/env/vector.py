"""The boom lift as a vectorised Gymnasium environment: N machines in one fleet, one run loop.

The N sub-environments are the machines of one batch (:func:`~skidsteer.run.simulation.
machine_runs`, each run the one ``simulate`` gives for its commands), so they share the
episode's scenario and clock: a scenario is drawn per episode for all, a payload and a sensor
seed per machine. All episodes end together at the scenario's end (truncated); the next
``step`` resets them all (Gymnasium's next-step autoreset), its actions ignored. A machine
is not terminated on its own (a fleet steps together: its run would have to go on, masked,
while the others run), so ``terminate_below_pa`` of the reward weights is not applied here;
the dp of every step is in ``infos["dp_min_pa"]``.

Registered beside the single environment: ``gym.make_vec("skidsteer/BoomLift-v0",
num_envs=8, vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space

from skidsteer.env.boom_lift import (
    DEFAULT_SCENARIOS,
    BoomLiftEnv,
    Episode,
    RewardWeights,
)
from skidsteer.run.scenarios import Scenario, resolve
from skidsteer.run.simulation import Run


class BoomLiftVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` boom lifts in one fleet (see the module docstring)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 8,
        scenarios: Sequence[str | Scenario] = DEFAULT_SCENARIOS,
        payloads_kg: Sequence[float] = (0.0, 160.0),
        sensors: str = "realistic",
        prediction: bool = True,
        overrides: dict[str, float] | None = None,
        weights: RewardWeights | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} must be a positive integer")
        one = BoomLiftEnv(scenarios, payloads_kg, sensors, prediction, overrides, weights)
        self.num_envs = num_envs
        self._one = one
        self.single_observation_space = one.observation_space
        self.single_action_space = one.action_space
        self.observation_space = batch_space(one.observation_space, num_envs)
        self.action_space = batch_space(one.action_space, num_envs)
        self._episode: Episode | None = None
        self._ended = False
        self.runs: list[Run] | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.close()
        one, rng = self._one, self.np_random
        options = options or {}
        sc = one.scenarios[int(rng.integers(len(one.scenarios)))]
        if "scenario" in options:
            s = options["scenario"]
            sc = resolve(s) if isinstance(s, str) else s
        payloads = [
            one.payloads_kg[int(i)] for i in rng.integers(len(one.payloads_kg), size=self.num_envs)
        ]
        payloads = [float(p) for p in options.get("payloads_kg", payloads)]
        seeds = [
            int(s) for s in options.get("sensor_seeds", rng.integers(2**31, size=self.num_envs))
        ]
        self._episode = Episode(sc, payloads, seeds, one.overrides, one.weights, one.prediction)
        self._ended = False
        self.runs = None
        self._info0 = {
            "scenario": sc.name,
            "payload_kg": np.array(payloads),
            "sensor_seed": np.array(seeds),
        }
        return self._episode.observe(), dict(self._info0)

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n = self.num_envs
        if self._episode is None:
            raise RuntimeError("step() before reset()")
        if self._ended:  # the next-step autoreset: all machines at once
            obs, info = self.reset()
            return obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), info
        a = np.asarray(actions, dtype=float).reshape(n, -1)[:, 0]
        rewards, terms, ended = self._episode.advance(a)
        if ended:
            self.runs = self._episode.result
            self._ended = True
        info: dict[str, Any] = dict(self._info0)
        for key in terms[0]:
            info[key] = np.array([t[key] for t in terms])
        truncations = np.full(n, ended)
        return self._episode.observe(), np.array(rewards), np.zeros(n, bool), truncations, info

    def close_extras(self, **kwargs: Any) -> None:
        if self._episode is not None:
            self._episode.close()
