"""``--robot.depth_noise``: the simulated Panda's depth images as a RealSense D4xx's, seeded per
episode; ``none`` (the default) keeps them exact; an unknown level is refused naming the levels."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.robots.pfm_sim_panda import PfmSimCameraConfig, PfmSimPandaConfig

pytestmark = pytest.mark.skipif(compat.LINE != "0.7", reason="LeRobot 0.7's sim-robot episode hooks")

SIZE = 48


def depth_images(noise: str, seed: int | None = 0, episodes: int = 1) -> list[np.ndarray]:
    """The front camera's depth (uint16 mm) at the start of each episode."""
    from lerobot.robots import make_robot_from_config

    cameras = {"front": PfmSimCameraConfig(width=SIZE, height=SIZE, use_depth=True)}
    robot = make_robot_from_config(PfmSimPandaConfig(cameras=cameras, seed=seed, depth_noise=noise))
    try:
        robot.connect()
        images = []
        for _ in range(episodes):
            observation = robot.get_observation()
            assert robot.get_observation()["front_depth"] is not None  # cached: no second draw
            images.append(observation["front_depth"])
            robot.send_action({k: observation[k] for k in robot.action_features})
            robot.start_episode()
        return images
    finally:
        robot.disconnect()


def test_depth_noise_is_seeded_per_episode_and_none_is_exact():
    (exact,) = depth_images("none")
    first, second = depth_images("medium", episodes=2)
    again, _ = depth_images("medium", episodes=2)
    assert first.dtype == np.uint16 and first.shape == (SIZE, SIZE, 1)
    assert np.array_equal(first, again)  # the same seed, the same noise
    assert not np.array_equal(first, second)  # each episode its own draw
    assert not np.array_equal(first, exact)
    both = (first > 0) & (exact > 0)
    error = first[both].astype(np.float64) - exact[both]
    assert np.median(np.abs(error)) < 10  # millimetres: noisy, still the same scene
    assert (first == 0).sum() > (exact == 0).sum()  # holes


def test_unknown_depth_noise_is_refused_naming_the_levels():
    with pytest.raises(ConfigError, match=r"depth_noise 'loud'.*\['none', 'low', 'medium', 'high'\]"):
        PfmSimPandaConfig(depth_noise="loud")
