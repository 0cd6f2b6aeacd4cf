"""The boom lift as a Gymnasium environment: one step a control sample, the action V_d.

The run loop of :mod:`skidsteer.run.simulation` is stepped from outside (it yields at each
control sample, as for a controller of the interface), so an episode is the run
:func:`~skidsteer.run.simulation.simulate` gives for the same commands, bit for bit; the run
itself is ``env.unwrapped.run`` once the episode is over.

- observation: what the machine measures, normalised: V / V_max, p_A / 100 bar, p_B / 100 bar,
  x / stroke, the joystick as read now and as the reference delay hands it on; with
  ``prediction`` also the observer's dp(k+n) of the baseline's plan and its dp estimate,
  / 100 bar (float64, each clipped to its box: the ratios to +-1.5, the pressures to
  +-5, 500 bar beyond the transducers' 400, the prediction to +-10).
- action: V_d / V_max in [-1, 1] (clipped).
- reward per step: -(``tracking_weight`` x mean |v - v_d| / v_full + ``switch_weight`` x the
  III<->IV switches + ``pressure_weight_per_bar`` x mean dp excursion [bar] below
  ``dp_low_pa`` or above ``dp_high_pa``) over the plant steps the action held, v_d the
  operator's demand (joystick x full speed, undelayed), all from the truth
  (:func:`step_reward`).
- terminated: dp below ``terminate_below_pa`` (a violent cycle: the machine is being
  hammered); truncated: the scenario's end.
- episodes: a scenario and a payload drawn from ``scenarios`` and ``payloads_kg`` with the
  environment's generator, and the sensor noise's seed from it too (``reset(seed=...)``
  gives the same episode); ``options={"scenario": ..., "payload_kg": ..., "sensor_seed":
  ...}`` fixes them.

The machine's MuJoCo callbacks stay installed while an episode is open (``close()`` or the
episode's end uninstalls them); runs on other threads go on beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from hydraulics.circuit import DISP, N_STATES, P_A, P_B
from skidsteer.run.control_sample import IO_COLUMNS
from skidsteer.run.controller import ControlInputs, ControllerSetup
from skidsteer.run.scenarios import OPERATOR_SCENARIOS, Scenario, resolve, with_payload
from skidsteer.run.sensors import sensor_overrides
from skidsteer.run.simulation import Run, machine_runs

#: The logged probe columns after the circuit states (simulation._machine_probes' order).
_V_COLUMN = N_STATES + 2
PRESSURE_SCALE_PA = 100e5

DEFAULT_SCENARIOS = (*OPERATOR_SCENARIOS, "lower-fast")


@dataclass(frozen=True)
class RewardWeights:
    """The reward's terms (see the module docstring)."""

    tracking_weight: float = 1.0  # per unit of mean |v - v_d| / v_full over a step
    switch_weight: float = 0.5  # per III<->IV switch
    pressure_weight_per_bar: float = 0.02  # per bar of mean excursion over a step
    dp_low_pa: float = 0.0  # below: quadrant III while lowering, II while lifting
    dp_high_pa: float = 200e5  # above: at the reliefs (210 bar)
    terminate_below_pa: float = -150e5


def switches(q: Sequence[float]) -> int:
    """III<->IV switches in a quadrant sequence (both sides lowering), as
    :meth:`~skidsteer.run.simulation.Run.quadrant_switches` counts them."""
    return sum(1 for a, b in zip(q, q[1:]) if a != b and a >= 3 and b >= 3)


def quadrant_of(disp_m3: float, dp_pa: float) -> int:
    """:func:`hydraulics.circuit.quadrant` of one sample, on floats (the reward's per-step
    arithmetic is a few plant steps: numpy's per-call cost would be most of it)."""
    if disp_m3 >= 0.0:
        return 1 if dp_pa >= 0.0 else 2
    return 4 if dp_pa >= 0.0 else 3


def step_reward(
    v_mps: Sequence[float],
    v_demand_mps: Sequence[float],
    q: Sequence[float],
    dp_pa: Sequence[float],
    v_full_mps: float,
    w: RewardWeights,
) -> tuple[float, dict[str, float]]:
    """The reward of one step from the truth over the plant steps it held (``q`` led by the
    quadrant of the step before, so a switch at the step's start counts; the others one per
    plant step), and its terms."""
    n = len(v_mps)
    tracking = sum(abs(a - b) for a, b in zip(v_mps, v_demand_mps)) / n / v_full_mps
    n_switch = switches(list(q))
    lo, hi = w.dp_low_pa, w.dp_high_pa
    excursion_bar = sum(max(lo - p, 0.0) + max(p - hi, 0.0) for p in dp_pa) / n / 1e5
    reward = -(
        w.tracking_weight * tracking
        + w.switch_weight * n_switch
        + w.pressure_weight_per_bar * excursion_bar
    )
    return reward, {"tracking": tracking, "switches": n_switch, "excursion_bar": excursion_bar}


class _External:
    """What the run loop is told of the controller: the environment's actions."""

    name = "gymnasium"
    plan = "baseline"


#: The observation's box: the ratios to +-1.5, the pressures to +-5 (500 bar), the joystick
#: to +-1, the prediction and the estimate to +-10.
OBSERVATION_BOUND = np.array([1.5, 5.0, 5.0, 1.5, 1.0, 1.0, 10.0, 10.0])


def observation_bound(prediction: bool) -> np.ndarray:
    return OBSERVATION_BOUND[: 8 if prediction else 6].copy()


class Episode:
    """One episode of N machines (one scenario, a payload and a sensor seed each): the run
    loop stepped one control sample at a time, the observations and the rewards."""

    def __init__(
        self,
        scenario: Scenario,
        payloads_kg: Sequence[float],
        sensor_seeds: Sequence[int],
        overrides: dict[str, float],
        weights: RewardWeights,
        prediction: bool,
    ) -> None:
        n = len(payloads_kg)
        self.weights, self.prediction = weights, prediction
        self.bound = observation_bound(prediction)
        scs = [with_payload(scenario, p) for p in payloads_kg]
        self.runs: Any = machine_runs(
            scs,
            list(payloads_kg),
            overrides,
            list(sensor_seeds),
            None,
            [{}] * n,
            None,
            _External(),
        )
        event = next(self.runs)
        self.setup = setup = event.setup
        self.vmax = setup.displacement_max_m3
        self.v_full = setup.velocity_max_mps
        self.stroke = setup.params.hydraulics.cylinder.stroke_m
        self.logged = event.logged
        t = np.arange(event.logged.shape[1]) * setup.params.simulation.timestep_s
        self.joystick = scenario.joystick(t)  # the operator's, shared by the machines
        self.k0 = event.step
        self.q_last: list[int | None] = [None] * n
        self.inputs = event.inputs
        self.result: list[Run] | None = None
        names = [
            "disp_meas_m3",
            "p_a_meas_pa",
            "p_b_meas_pa",
            "x_meas_m",
            "joystick",
            "joystick_delayed",
            "dp_pred_pa",
            "dp_hat_pa",
        ][: len(self.bound)]
        self._columns = np.array([IO_COLUMNS.index(c) for c in names])
        p = 1.0 / PRESSURE_SCALE_PA
        self._scale = np.array([1.0 / self.vmax, p, p, 1.0 / self.stroke, 1.0, 1.0, p, p])[
            : len(self.bound)
        ]

    def observe(self) -> np.ndarray:
        """(N, 6 or 8) observations (see the module docstring): the inputs' columns scaled
        and clipped, three array operations (a step's budget is a few microseconds)."""
        obs = self.inputs.io[:, self._columns] * self._scale
        np.maximum(obs, -self.bound, out=obs)
        return np.minimum(obs, self.bound, out=obs)

    def advance(self, actions: np.ndarray) -> tuple[list[float], list[dict[str, float]], bool]:
        """Apply ``actions`` (N,) in [-1, 1] until the next sample: each machine's reward and
        its terms, and whether the scenario ended (the runs are then :attr:`result`)."""
        a = np.minimum(np.maximum(np.asarray(actions, dtype=float).reshape(-1), -1.0), 1.0)
        ended = False
        try:
            event = self.runs.send(a * self.vmax)
            k1 = event.step
            self.inputs = event.inputs
        except StopIteration as stop:
            self.result = stop.value
            self.runs = None
            ended = True
            k1 = self.logged.shape[1]
        out = [self._reward(m, self.k0, k1) for m in range(len(a))]
        self.k0 = k1
        return [r for r, _ in out], [t for _, t in out], ended

    def close(self) -> None:
        if self.runs is not None:
            self.runs.close()  # the run loop's finally: the callbacks uninstalled
            self.runs = None

    def _reward(self, m: int, k0: int, k1: int) -> tuple[float, dict[str, float]]:
        rows = self.logged[m, k0:k1]
        if not len(rows):
            return 0.0, {"tracking": 0.0, "switches": 0, "excursion_bar": 0.0, "dp_min_pa": 0.0}
        dp = (rows[:, P_A] - rows[:, P_B]).tolist()
        q = [quadrant_of(v, p) for v, p in zip(rows[:, DISP].tolist(), dp)]
        last = self.q_last[m]
        q_led = q if last is None else [last, *q]
        self.q_last[m] = q[-1]
        v_d = (self.joystick[k0:k1] * self.v_full).tolist()
        v = rows[:, _V_COLUMN].tolist()
        reward, terms = step_reward(v, v_d, q_led, dp, self.v_full, self.weights)
        terms["dp_min_pa"] = min(dp)
        return reward, terms


class BoomLiftEnv(gym.Env):
    """The boom lift, one control sample a step (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenarios: Sequence[str | Scenario] = DEFAULT_SCENARIOS,
        payloads_kg: Sequence[float] = (0.0, 160.0),
        sensors: str = "realistic",
        prediction: bool = True,
        overrides: dict[str, float] | None = None,
        weights: RewardWeights | None = None,
    ) -> None:
        if not scenarios or not payloads_kg:
            raise ValueError("an environment needs at least one scenario and one payload")
        self.scenarios = [resolve(s) if isinstance(s, str) else s for s in scenarios]
        self.payloads_kg = [float(p) for p in payloads_kg]
        self.overrides = {**sensor_overrides(sensors), **(overrides or {})}
        self.prediction = prediction
        self.weights = weights or RewardWeights()
        bound = observation_bound(prediction)
        self.observation_space = gym.spaces.Box(-bound, bound, dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float64)
        self._episode: Episode | None = None
        self.run: Run | None = None

    def draw(self, options: dict[str, Any] | None) -> tuple[Scenario, float, int]:
        """The episode's scenario, payload and sensor seed, from the generator or ``options``."""
        options = options or {}
        rng = self.np_random
        sc = self.scenarios[int(rng.integers(len(self.scenarios)))]
        payload = self.payloads_kg[int(rng.integers(len(self.payloads_kg)))]
        sensor_seed = int(rng.integers(2**31))
        if "scenario" in options:
            s = options["scenario"]
            sc = resolve(s) if isinstance(s, str) else s
        payload = float(options.get("payload_kg", payload))
        return sc, payload, int(options.get("sensor_seed", sensor_seed))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.close()
        sc, payload, sensor_seed = self.draw(options)
        self.run = None
        self._episode = Episode(
            sc, [payload], [sensor_seed], self.overrides, self.weights, self.prediction
        )
        self._info0 = {"scenario": sc.name, "payload_kg": payload, "sensor_seed": sensor_seed}
        return self._episode.observe()[0], dict(self._info0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ep = self._episode
        if ep is None or ep.runs is None:
            raise RuntimeError("step() before reset(), or after the episode's end")
        rewards, terms, truncated = ep.advance(np.asarray(action, dtype=float).reshape(-1)[:1])
        if truncated:
            self.run = ep.result[0]
        t = terms[0]
        terminated = bool(t.pop("dp_min_pa") < self.weights.terminate_below_pa)
        if terminated and not truncated:
            self.close()
        return ep.observe()[0], rewards[0], terminated, truncated, {**self._info0, **t}

    @property
    def inputs(self) -> ControlInputs:
        """The present sample's inputs, as a controller of the interface receives them (to
        drive the environment with one: ``ctl.command_m3(env.inputs)``)."""
        return self._episode.inputs

    @property
    def setup(self) -> ControllerSetup:
        """The episode's :class:`~skidsteer.run.controller.ControllerSetup` (``ctl.start``)."""
        return self._episode.setup

    def close(self) -> None:
        if self._episode is not None:
            self._episode.close()
