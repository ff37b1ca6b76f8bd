"""pmech.gym: the Gymnasium environment and its vector version over PlantBatch."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pmech
import pytest

import needs

gymnasium = needs.module("gymnasium")
import pmech.gym  # noqa: E402  (registers the environment)
from gymnasium.utils.env_checker import check_env  # noqa: E402


@pytest.mark.parametrize(
    ("preset", "action"), [("ideal", "forces"), ("realistic", "forces"), ("realistic", "residual")]
)
def test_check_env_passes(preset: str, action: str) -> None:
    env = gymnasium.make(pmech.gym.ENV_ID, preset=preset, action=action, duration=0.05)
    check_env(env.unwrapped, skip_render_check=True)


def test_import_pmech_works_without_gymnasium() -> None:
    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "import pmech\n"
        "assert 'pmech.gym' not in sys.modules\n"
        "try:\n    import pmech.gym\nexcept ImportError:\n    print('no gym')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "no gym"


def test_the_documented_spaces_and_truncation() -> None:
    env = gymnasium.make(pmech.gym.ENV_ID, duration=0.01)
    obs, info = env.reset(seed=1)
    assert obs.shape == (18,) == (len(pmech.gym.OBSERVATION),)
    plant = env.unwrapped.plant
    np.testing.assert_array_equal(env.action_space.high, [plant.force_limit] * 4)
    r = pmech.paper_trajectory(0.0)
    np.testing.assert_array_equal(obs[9:], np.concatenate([r.position, r.velocity, r.acceleration]))
    hold = plant.drive_forces
    for k in range(1, 11):
        obs, reward, terminated, truncated, info = env.step(hold)
        assert not terminated and truncated == (k == 10)
        assert info["t"] == pytest.approx(k * 1e-3)
        assert -5.0 < reward <= 0.0
    np.testing.assert_array_equal(obs[:4], plant.lengths)  # ideal: exact encoders


def test_the_reward_is_the_documented_one() -> None:
    env = pmech.gym.TiltingHeadEnv("ideal", duration=0.01, effort_weight=0.5)
    env.reset(seed=0)
    action = np.array([100.0, 200.0, -300.0, 400.0])
    _, reward, *_ = env.step(action)
    d_d = pmech.ik(pmech.Params.paper(), pmech.paper_trajectory(1e-3).position)
    tracking = np.linalg.norm(env.plant.lengths - d_d) / 1e-3
    effort = np.mean((action / env.plant.force_limit) ** 2)
    assert reward == pytest.approx(-(tracking + 0.5 * effort), rel=1e-12)


def test_a_zero_residual_is_the_built_in_controller() -> None:
    """Residual mode with a zero residual: the plant follows simulate_paper's run for
    the plant's noise seed (the default controller is simulate_paper's)."""
    env = pmech.gym.TiltingHeadEnv("realistic", action="residual", duration=0.3)
    env.reset(seed=5)
    steps = 0
    truncated = False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(np.zeros(4))
        assert not terminated
        steps += 1
    run = pmech.simulate_paper(preset="realistic", seed=env.plant.seed, duration=(steps + 1) * 1e-3, entry="paper")
    np.testing.assert_array_equal(env.plant.task, run.task[steps])


def test_leaving_the_workspace_terminates_the_episode() -> None:
    env = gymnasium.make(pmech.gym.ENV_ID, duration=20.0)
    env.reset(seed=0)
    push = np.array([2000.0, -2000.0, 2000.0, -2000.0])
    for _ in range(20_000):
        obs, reward, terminated, truncated, info = env.step(push)
        if terminated:
            break
    assert terminated and not truncated
    assert info["reason"] == "stroke" or info["reason"].startswith("plant")
    assert np.isfinite(obs).all() and np.isfinite(reward)
    env.reset()  # and the next episode starts


def test_bad_actions_raise() -> None:
    env = gymnasium.make(pmech.gym.ENV_ID)
    env.reset(seed=0)
    with pytest.raises(pmech.PlantError):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError):
        pmech.gym.TiltingHeadEnv(action="torque")
    with pytest.raises(gymnasium.error.ResetNeeded):
        pmech.gym.TiltingHeadEnv().step(np.zeros(4))


@pytest.mark.parametrize("action", ["forces", "residual"])
def test_the_vector_env(action: str) -> None:
    n, steps = 4, 5
    envs = gymnasium.make_vec(
        pmech.gym.ENV_ID,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        preset="realistic",
        action=action,
        duration=steps * 1e-3,
    )
    assert isinstance(envs.unwrapped, pmech.gym.TiltingHeadVectorEnv)
    obs, _ = envs.reset(seed=3)
    assert obs.shape == (n, 18) and envs.single_observation_space.contains(obs[0])
    plants = envs.unwrapped.plants
    # Row i is a Plant with plant i's seed, stepped with the same commands.
    singles = [pmech.Plant("realistic", seed=s) for s in plants.seeds]
    first = [p.reset() for p in singles]
    np.testing.assert_array_equal(obs[:, :4], [m.lengths for m in first])
    hold = plants.drive_forces if action == "forces" else np.zeros((n, 4))
    for k in range(1, steps + 1):
        obs, rewards, terminated, truncated, info = envs.step(hold)
        assert rewards.shape == (n,) and not terminated.any()
        assert truncated.all() == (k == steps)
    if action == "forces":
        last = [[p.step(f) for _ in range(steps)][-1] for p, f in zip(singles, hold)]
        np.testing.assert_array_equal(obs[:, 4:8], [m.rates for m in last])
        np.testing.assert_array_equal(plants.task, [p.task for p in singles])
    # Next-step autoreset: the step after the end gives the first observations, reward 0.
    obs, rewards, terminated, truncated, _ = envs.step(hold)
    assert (rewards == 0).all() and not (terminated | truncated).any()
    assert (plants.t == 0).all()
    np.testing.assert_array_equal(obs[:, 9:12], np.tile(pmech.paper_trajectory(0.0).position, (n, 1)))
    envs.close()


def test_a_vector_env_ends_only_the_failing_episode() -> None:
    envs = pmech.gym.TiltingHeadVectorEnv(3, "ideal", duration=20.0)
    envs.reset(seed=0)
    actions = np.tile(envs.plants.drive_forces[0], (3, 1))
    actions[2] = [2000.0, -2000.0, 2000.0, -2000.0]
    for _ in range(20_000):
        obs, rewards, terminated, truncated, info = envs.step(actions)
        if terminated.any():
            break
    assert terminated.tolist() == [False, False, True]
    assert info["reason"][2] is not None and np.isfinite(obs).all() and np.isfinite(rewards).all()
    obs, rewards, terminated, truncated, _ = envs.step(actions)
    assert envs.plants.t[2] == 0.0 and rewards[2] == 0.0 and envs.plants.t[0] > 0.0
    with pytest.raises(pmech.PlantError):
        envs.step(np.full((3, 4), np.nan))
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((2, 4)))


def test_public_names_have_docstrings() -> None:
    for name in pmech.gym.__all__:
        obj = getattr(pmech.gym, name)
        if isinstance(obj, (str, list)):
            continue
        assert (obj.__doc__ or "").strip(), name
