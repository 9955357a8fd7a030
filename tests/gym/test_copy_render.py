"""Copies and pictures of the environments.

Rules checked: an env pickled (or deep-copied) after 5 steps, or mid-way through a vector
env's autoresets, goes on step for step exactly like the original, movable obstacles and
lamps included; ``render_mode="rgb_array"`` gives an (H, W, 3) uint8 picture in which the
robot, its path and the lamps show, and Gymnasium's checker passes with it; the spec tells
the episode length; float32 spaces hold float32 observations.
"""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ens3.gym
from ens3.common.errors import Ens3Error
from ens3.gym import KheperaEnv, KheperaVectorEnv
from ens3.gym.render import LAMP, PATH, ROBOT


def _run(env: gym.Env | KheperaVectorEnv, actions: np.ndarray) -> list[tuple]:
    return [tuple(np.asarray(x).tolist() if not isinstance(x, dict) else sorted(x)
                  for x in env.step(a)) for a in actions]


@pytest.mark.parametrize("copier", ["loads", "deepcopy"])
@pytest.mark.parametrize("env_id, world", [("ens3/Khepera-v0", "simple"),
                                           ("ens3/KheperaPhototaxis-v0", "light_obstacles")])
def test_a_copy_after_five_steps_goes_on_like_the_original(env_id: str, world: str,
                                                           copier: str) -> None:
    """gym.make's env, pickled (or deep-copied) after 5 steps: the copy and the original
    give the same observations, rewards and flags for the next 300 steps, through the end
    of an episode and the next reset (``simple`` has a pushable cylinder)."""
    env = gym.make(env_id, world=world, steps=200)
    env.reset(seed=4)
    rng = np.random.default_rng(2)
    for a in rng.uniform(-1, 1, (5, 2)):
        env.step(a)
    twin = pickle.loads(pickle.dumps(env)) if copier == "loads" else copy.deepcopy(env)
    actions = rng.uniform(-0.2, 1.0, (300, 2))
    for a in actions:
        got, want = env.step(a), twin.step(a)
        assert np.array_equal(got[0], want[0]) and got[1:4] == want[1:4]
        if got[2] or got[3]:
            assert np.array_equal(env.reset()[0], twin.reset()[0])
    env.close()
    twin.close()


def test_a_pickled_vector_env_goes_on_through_autoresets() -> None:
    """A vector env pickled after restarts in place (its rows out of step) continues like
    the original, autoresets included."""
    envs = KheperaVectorEnv(4, ["simple", "open_arena", "challenging", "simple"], steps=60)
    envs.reset(seed=8)
    rng = np.random.default_rng(3)
    for a in rng.uniform(0.0, 1.0, (90, 4, 2)):
        envs.step(a)
    twin = pickle.loads(pickle.dumps(envs))
    for a in rng.uniform(-0.2, 1.0, (150, 4, 2)):
        got, want = envs.step(a), twin.step(a)
        for x, y in zip(got[:4], want[:4], strict=True):
            assert np.array_equal(x, y)
    envs.close()
    twin.close()


def test_rgb_array_render_is_a_picture_of_the_episode() -> None:
    """render() is (H, W, 3) uint8: the robot's colour where it is, the path's colour behind
    it, the lamp's colour at the lamp; a fresh frame every call."""
    env = gym.make("ens3/KheperaPhototaxis-v0", render_mode="rgb_array", steps=100)
    env.reset(seed=1)
    for _ in range(30):
        if any(env.step(np.array([0.4, 0.5]))[2:4]):
            break
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[1] == 480
    colours = {tuple(c) for c in frame.reshape(-1, 3)}
    assert {ROBOT, PATH, LAMP} <= colours
    canvas = env.unwrapped._canvas
    bodies = env.unwrapped._robots.bodies
    x, y, theta = bodies.poses()[0]
    behind = 0.5 * env.unwrapped.robot.radius  # the centre itself is the heading stroke
    col, row = canvas.px(x - behind * np.cos(theta), y - behind * np.sin(theta))
    assert tuple(frame[int(row), int(col)]) == ROBOT  # the robot is drawn where it is
    again = env.render()
    assert again is not frame and np.array_equal(again, frame)
    env.close()


@pytest.mark.parametrize("env_id", sorted(ens3.gym.IDS))
def test_check_env_passes_with_rendering(env_id: str) -> None:
    """Gymnasium's checker, render check included, finds nothing wrong (warnings are errors
    in this suite); metadata declares the modes and the frame rate."""
    env = gym.make(env_id, steps=40, render_mode="rgb_array")
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    assert env.metadata["render_fps"] == 10
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_spec_tells_the_episode_length_and_float32_spaces() -> None:
    """spec.max_episode_steps is the episode length T (no TimeLimit wrapper needed); with
    dtype=np.float32 the spaces and observations are float32."""
    assert gym.make("ens3/Khepera-v0").spec.max_episode_steps == 2000
    assert gym.make("ens3/Khepera-v0", steps=300).spec.max_episode_steps == 300
    envs = gym.make_vec("ens3/Khepera-v0", num_envs=2, steps=50)
    assert envs.spec.max_episode_steps == 50
    env = gym.make("ens3/KheperaPhototaxis-v0", dtype=np.float32, steps=20)
    assert env.observation_space.dtype == np.float32 and env.action_space.dtype == np.float32
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs in env.observation_space
    assert env.step(env.action_space.sample())[0].dtype == np.float32
    check_env(env.unwrapped)


def test_phototaxis_without_lamps_is_refused() -> None:
    """A phototaxis env in a world with no lamps is a one-line error naming the world."""
    with pytest.raises(Ens3Error, match="world challenging: no lamps"):
        KheperaEnv("challenging", task="phototaxis")
    with pytest.raises(Ens3Error, match="no lamps"):
        gym.make_vec("ens3/KheperaPhototaxis-v0", num_envs=2, world="open_arena")


def test_human_mode_shows_every_frame(monkeypatch: pytest.MonkeyPatch) -> None:
    """render_mode="human" draws the rgb_array frame of each reset and step in its window
    (the window itself — matplotlib's — replaced here by a recorder) and closes it."""
    import ens3.gym.window as window

    shown: list[np.ndarray] = []
    closed: list[object] = []
    monkeypatch.setattr(window, "show", lambda w, frame, fps: shown.append(frame) or "win")
    monkeypatch.setattr(window, "close", closed.append)
    env = KheperaEnv("simple", steps=5, render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.2, 0.2]))
    assert len(shown) == 4 and all(f.shape == shown[0].shape and f.dtype == np.uint8
                                   for f in shown)
    assert env.render() is None and len(shown) == 5
    twin = pickle.loads(pickle.dumps(env))  # the window is not copied
    assert twin._window is None
    env.close()
    assert closed == ["win"]
