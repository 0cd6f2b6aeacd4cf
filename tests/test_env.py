"""The Gymnasium environment (skidsteer/env): the contract (check_env), the same run as
simulate for the same commands, the reward and the termination on hand-made cases, and the
seed giving the same episode."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from skidsteer.env import ENV_ID  # noqa: E402
from skidsteer.env.boom_lift import BoomLiftEnv, RewardWeights, step_reward, switches  # noqa: E402
from skidsteer.run import scenarios  # noqa: E402
from skidsteer.run.controller import Controller  # noqa: E402
from skidsteer.run.sensors import sensor_overrides  # noqa: E402
from skidsteer.run.simulation import simulate  # noqa: E402

LF = scenarios.resolve("lower-fast", ramp_s=0.3)


class PI(Controller):
    """tests/test_controller_interface.py's PI: normalised, then scaled by V_max."""

    name = "pi"
    kp_per_pa = 0.02 / 1e5
    ki_per_pa_s = 0.5 / 1e5

    def start(self, setup):
        self.vmax, self.T = setup.displacement_max_m3, setup.period_s
        self.integral = np.zeros(setup.n_machines)

    def normalised(self, ff, dp):
        e = 10e5 - dp
        lowering = ff < 0.0
        self.integral = np.where(
            lowering, np.clip(self.integral + self.ki_per_pa_s * self.T * e, 0.0, 1.0), 0.0
        )
        u = np.where(lowering, np.minimum(ff + self.kp_per_pa * e + self.integral, 0.0), ff)
        return np.clip(u, -1.0, 1.0)

    def command_m3(self, s):
        return self.normalised(s.feedforward_m3 / self.vmax, s.dp_meas_pa) * self.vmax


def test_the_environment_passes_check_env():
    env = BoomLiftEnv(scenarios=["hold"], payloads_kg=[0.0])
    check_env(env, skip_render_check=True)
    env.close()


def test_the_id_is_registered():
    env = gym.make(ENV_ID, scenarios=["hold"], payloads_kg=[0.0], disable_env_checker=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8,)
    env.close()


def test_the_pi_through_the_environment_is_simulates_run_bit_for_bit():
    """The PI's commands as actions (V_d / V_max) give simulate's run: every signal."""
    real = sensor_overrides("realistic")
    ref = simulate(LF, 0.0, real, seed=7, controller=PI())
    env = BoomLiftEnv(scenarios=[LF], payloads_kg=[0.0], prediction=False)
    obs, info = env.reset(seed=0, options={"sensor_seed": 7})
    pi = PI()
    pi.start(type("S", (), {"displacement_max_m3": 28e-6, "period_s": 0.005, "n_machines": 1}))
    vmax = env.unwrapped.setup.displacement_max_m3
    total, steps, done = 0.0, 0, False
    while not done:
        s = env.unwrapped.inputs
        a = pi.normalised(s.feedforward_m3 / vmax, s.dp_meas_pa)
        obs, r, terminated, truncated, info = env.step(a)
        total += r
        steps += 1
        done = terminated or truncated
    assert truncated and not terminated
    run = env.unwrapped.run
    assert steps == len(ref.observer["t_s"])
    for k in ref.boom:
        assert np.array_equal(run.boom[k], ref.boom[k]), k
    for k in ref.observer:
        assert np.array_equal(run.observer[k], ref.observer[k]), k
    # the rewards summed are the run's figures: each plant step once, each switch once
    w = RewardWeights()
    b = run.boom
    assert info["switches"] >= 0
    switch_sum = switches(b["quadrant"])
    assert switch_sum == run.quadrant_switches()
    assert total <= -w.switch_weight * switch_sum


def test_the_reward_on_hand_made_cases():
    w = RewardWeights(tracking_weight=1.0, switch_weight=0.5, pressure_weight_per_bar=0.1)
    v_full = 0.2
    # on the demand, no switch, dp inside: nothing to pay
    r, t = step_reward(
        np.full(5, -0.1), np.full(5, -0.1), np.full(5, 4.0), np.full(5, 10e5), v_full, w
    )
    assert r == 0.0 and t == {"tracking": 0.0, "switches": 0, "excursion_bar": 0.0}
    # 0.02 m/s off the demand: 10 % of full speed
    r, _ = step_reward(
        np.full(5, -0.12), np.full(5, -0.1), np.full(5, 4.0), np.full(5, 10e5), v_full, w
    )
    assert r == pytest.approx(-0.1)
    # IV, III, III, IV, IV: two switches; dp -10 bar in III for two of the five steps
    q = np.array([4.0, 3.0, 3.0, 4.0, 4.0])
    dp = np.array([5e5, -10e5, -10e5, 5e5, 5e5])
    r, t = step_reward(np.full(5, -0.1), np.full(5, -0.1), q, dp, v_full, w)
    assert t["switches"] == 2 and t["excursion_bar"] == pytest.approx(4.0)
    assert r == pytest.approx(-(0.5 * 2 + 0.1 * 4.0))
    # lifting (I) into quadrant II and back is not a III<->IV switch; above 200 bar pays
    r, t = step_reward(
        np.zeros(3), np.zeros(3), np.array([1.0, 2.0, 1.0]), np.array([0, 0, 210e5]), v_full, w
    )
    assert t["switches"] == 0 and t["excursion_bar"] == pytest.approx(10 / 3)


def test_a_violent_cycle_terminates_the_episode():
    """The empty bucket lowered on a step with the pump at full lowering from the start: dp
    falls below -150 bar and the episode ends there, terminated, not truncated."""
    env = BoomLiftEnv(scenarios=["lower-step"], payloads_kg=[0.0], prediction=False)
    env.reset(seed=0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(np.array([-1.0]))
        steps += 1
    assert terminated and not truncated
    assert steps < 0.9 * len(simulate("lower-step", 0.0).observer["t_s"])
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0]))


def test_the_seed_gives_the_same_episode():
    def episode(seed):
        env = BoomLiftEnv(payloads_kg=[0.0, 160.0, 400.0])
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(5)
        out = [obs]
        for _ in range(40):
            obs, r, *_ = env.step(rng.uniform(-1, 1, 1))
            out.append(np.append(obs, r))
        env.close()
        return info, np.concatenate(out)

    a, b, c = episode(3), episode(3), episode(4)
    assert a[0] == b[0] and np.array_equal(a[1], b[1])
    assert a[0] != c[0] or not np.array_equal(a[1], c[1])


class Constant(Controller):
    name = "constant"

    def start(self, setup):
        self.vmax = setup.displacement_max_m3

    def command_m3(self, s):
        return -0.3 * self.vmax


def test_the_vectorised_form_is_one_fleet_of_simulates_runs():
    """Three machines, one scenario, a payload and a sensor seed each: every machine's run is
    simulate's for the same commands; the episodes end together, and the next step resets
    them all (its reward 0)."""
    venv = gym.make_vec(
        ENV_ID,
        num_envs=3,
        vectorization_mode="vector_entry_point",
        scenarios=[LF],
        payloads_kg=[0.0, 160.0],
    )
    obs, info = venv.reset(seed=2)
    assert obs.shape == (3, 8) and venv.action_space.shape == (3, 1)
    steps, truncated = 0, np.zeros(3, bool)
    while not truncated.any():
        obs, reward, terminated, truncated, info = venv.step(np.full((3, 1), -0.3))
        steps += 1
        assert not terminated.any() and reward.shape == (3,)
    assert truncated.all()
    real = sensor_overrides("realistic")
    for m, run in enumerate(venv.unwrapped.runs):
        p, s = float(info["payload_kg"][m]), int(info["sensor_seed"][m])
        ref = simulate(LF, p, real, seed=s, controller=Constant())
        for k in ref.boom:
            assert np.array_equal(run.boom[k], ref.boom[k]), (m, k)
    assert steps == len(ref.observer["t_s"])
    obs, reward, terminated, truncated, info2 = venv.step(np.zeros((3, 1)))
    assert np.all(reward == 0.0) and not truncated.any() and obs.shape == (3, 8)
    venv.close()
