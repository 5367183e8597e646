"""The Meta-World env: all 50 tasks build, reset from a seed and emit a cropped cloud; the cloud
lies on the scene's surfaces (checked against MuJoCo's own ray casts); seeds give Meta-World's
own scenes; actions, success, time limit, video frames; the MuJoCo 4 patch."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

# A module of the package itself: where Meta-World is missing, "metaworld" alone would import
# this test folder as a namespace package (tests/envs is on sys.path).
pytest.importorskip("metaworld.env_dict", reason="Meta-World is not installed (the [metaworld] extra)")

import lerobot_pointflowmatch  # noqa: E402,F401  (registers the gym ids)
from lerobot_pointflowmatch.envs.metaworld import defaults  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld.compat import apply_mujoco4_patch  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld.env import VIDEO_BACKGROUND, MetaWorldPointCloudEnv  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld.registration import gym_id  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld.tasks import TASKS, expert_class_name  # noqa: E402

VISIBLE = np.array([1, 1, 1, 0, 0, 0], dtype=np.uint8)  # geom groups the env draws


def in_crop(cloud: np.ndarray, boxes=defaults.CROP_BOXES, tol: float = 1e-6) -> np.ndarray:
    """(N,) whether each point lies in any crop box."""
    inside = np.zeros(len(cloud), dtype=bool)
    for low, high in boxes:
        inside |= ((cloud[:, :3] >= np.array(low) - tol) & (cloud[:, :3] <= np.array(high) + tol)).all(1)
    return inside


# ---------------------------------------------------------------------- Meta-World's own tables


def test_the_task_table_is_metaworlds_mt50():
    import metaworld.policies
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS, MT50_V3

    assert TASKS == tuple(ALL_V3_ENVIRONMENTS) == tuple(MT50_V3)
    for task in TASKS:
        assert hasattr(metaworld.policies, expert_class_name(task)), task


def test_the_patch_is_applied_once_and_writes_metaworlds_weld():
    """MuJoCo 4's 12th number of a weld (recompute its pose in mj_setConst) is off: the weld
    keeps Meta-World's identity pose and torque scale 5."""
    assert apply_mujoco4_patch() is False  # the env module applied it; again changes nothing
    env = MetaWorldPointCloudEnv("reach", render_mode=None, num_points=16)
    try:
        model = env.unwrapped_metaworld.model
        welds = [i for i in range(model.neq) if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD]
        assert welds and model.eq_data.shape[1] == 12
        for i in welds:
            np.testing.assert_array_equal(model.eq_data[i], [0, 0, 0, 0, 0, 0, -1, 0, 0, 0, 5, 0])
    finally:
        env.close()


# ---------------------------------------------------------------------- every task


@pytest.mark.parametrize("task", TASKS)
def test_every_task_builds_resets_from_its_seed_and_crops_its_cloud(task):
    env = MetaWorldPointCloudEnv(task, render_mode=None)
    try:
        first, info = env.reset(seed=0)
        assert info == {"is_success": False, "task": task}
        first_raw = env.metaworld_observation
        cloud, state = first["pointcloud"], first["agent_pos"]
        assert cloud.shape == (512, 3) and cloud.dtype == np.float32 and np.isfinite(cloud).all()
        assert state.shape == (9,) and state.dtype == np.float32
        assert in_crop(cloud).all(), f"{(~in_crop(cloud)).sum()} points outside the crop boxes"
        assert len(np.unique(cloud, axis=0)) == 512  # enough points to sample from, no repeats
        assert env.observation_space.contains(first)
        np.testing.assert_array_equal(state[:3], first_raw[:3].astype(np.float32))  # the hand

        other, _ = env.reset(seed=1)  # another placement of the objects (and goal)
        assert not np.array_equal(other["pointcloud"], cloud)
        assert not np.array_equal(env.metaworld_observation, first_raw)
        # The hand starts where Meta-World puts it in every episode (to within the settling of
        # its 50 reset steps, which the objects' placement touches: 10 um on door-lock).
        np.testing.assert_allclose(other["agent_pos"], state, atol=1e-3)

        again, _ = env.reset(seed=0)  # after another episode: the same scene, bit for bit
        np.testing.assert_array_equal(again["pointcloud"], cloud)
        np.testing.assert_array_equal(again["agent_pos"], state)
        np.testing.assert_array_equal(env.metaworld_observation, first_raw)

        obs, reward, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
        assert obs["pointcloud"].shape == (512, 3) and in_crop(obs["pointcloud"]).all()
        assert np.isfinite(reward) and not truncated and info["is_success"] is terminated
    finally:
        env.close()


@pytest.mark.filterwarnings("ignore:Constant.*too high:UserWarning")  # the raw expert, unfiltered
@pytest.mark.parametrize("task", ["push-v3", "door-open-v3"])
def test_a_seed_gives_metaworlds_own_scene_and_dynamics(task):
    """Our env, fresh, against Meta-World driven the way DP3 and LeRobot drive it (MT1's task,
    unfrozen placements, ``env.seed(s); env.reset()``): the same observations through 25 expert
    steps, and a second env of ours gives the same cloud."""
    import metaworld.policies

    mt1 = metaworld.MT1(task, seed=42)
    reference = mt1.train_classes[task]()
    reference.set_task(mt1.train_tasks[0])
    reference._freeze_rand_vec, reference.seeded_rand_vec = False, True
    ours, twin = (
        MetaWorldPointCloudEnv(task, render_mode=None),
        MetaWorldPointCloudEnv(task, render_mode=None),
    )
    try:
        reference.seed(7)
        raw, _ = reference.reset()
        obs, _ = ours.reset(seed=7)
        np.testing.assert_array_equal(ours.metaworld_observation, raw)
        np.testing.assert_array_equal(twin.reset(seed=7)[0]["pointcloud"], obs["pointcloud"])
        expert = getattr(metaworld.policies, expert_class_name(task))()
        for _ in range(25):
            raw, *_ = reference.step(np.clip(expert.get_action(raw.copy()), -1, 1).astype(np.float32))
            ours.step(ours.expert_action())
            np.testing.assert_array_equal(ours.metaworld_observation, raw)
    finally:
        reference.close()
        ours.close()
        twin.close()


# ---------------------------------------------------------------------- the cloud is the scene


def ray_gaps(
    model: mujoco.MjModel, data: mujoco.MjData, origin: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """(N,) for each point, how far (metres) its distance from ``origin`` is from the nearest
    place where the ray from ``origin`` through it crosses a drawn surface: a geom of the drawn
    groups (every crossing, by MuJoCo's ``mj_ray``, re-cast past each hit, since the renderer
    can see through a mesh's back faces) or a visible site sphere (analytically)."""
    spheres = [
        i
        for i in range(model.nsite)
        if model.site_group[i] <= 2
        and model.site_rgba[i, 3] > 0
        and model.site_type[i] == mujoco.mjtGeom.mjGEOM_SPHERE
    ]
    geom = np.zeros(1, dtype=np.int32)
    gaps = np.empty(len(points))
    for k, point in enumerate(points):
        direction = point - origin
        distance = np.linalg.norm(direction)
        direction = direction / distance
        crossings, travelled = [], 0.0
        for _ in range(40):
            hit = mujoco.mj_ray(model, data, origin + travelled * direction, direction, VISIBLE, 1, -1, geom)
            if hit < 0:
                break
            crossings.append(travelled + hit)
            travelled += hit + 1e-5
            if travelled > distance + 0.01:
                break
        for s in spheres:
            offset = origin - data.site_xpos[s]
            b = offset @ direction
            disc = b * b - (offset @ offset - model.site_size[s, 0] ** 2)
            if disc >= 0:
                crossings += [-b - np.sqrt(disc), -b + np.sqrt(disc)]
        gaps[k] = min((abs(distance - c) for c in crossings), default=np.inf)
    return gaps


def surface_errors(
    env: MetaWorldPointCloudEnv, cloud: np.ndarray, camera: str = defaults.CLOUD_CAMERA
) -> tuple[np.ndarray, np.ndarray]:
    """(gaps of the pixel-centre rays, gaps allowing the rays half a pixel away) of a cloud made
    by ``camera`` alone: silhouette pixels and tessellated curved surfaces put a point a
    fraction of a pixel off the analytic geometry's silhouette."""
    mw = env.unwrapped_metaworld
    model, data = mw.model, mw.data
    camera = model.camera(camera).id
    origin = data.cam_xpos[camera].copy()
    axes = data.cam_xmat[camera].reshape(3, 3)
    pixel = np.tan(np.deg2rad(model.cam_fovy[camera]) / 2) / (env.cloud.camera_height / 2)
    points = cloud.astype(np.float64)
    centre = ray_gaps(model, data, origin, points)
    best = centre.copy()
    for k in np.flatnonzero(centre > 1e-3):
        distance = np.linalg.norm(points[k] - origin)
        direction = (points[k] - origin) / distance
        for du, dv in [
            (0.5, 0),
            (-0.5, 0),
            (0, 0.5),
            (0, -0.5),
            (0.5, 0.5),
            (-0.5, -0.5),
            (0.5, -0.5),
            (-0.5, 0.5),
        ]:
            moved = origin + distance * (direction + pixel * (du * axes[:, 0] + dv * axes[:, 1]))
            best[k] = min(best[k], ray_gaps(model, data, origin, moved[None])[0])
    return centre, best


@pytest.mark.parametrize("task", ["push-v3", "door-open-v3", "coffee-pull-v3", "stick-push-v3"])
def test_the_cloud_lies_on_the_scenes_surfaces(task):
    """Every point is where its camera ray meets the scene's geometry as MuJoCo's ray casting
    computes it: 98 % within 1 mm on the pixel-centre ray, all within 5 mm of a ray half a pixel
    away (measured: 99.6 to 100 % and 3.1 mm at worst over 17 tasks). The same cloud moved by
    1 cm fails, so the check can."""
    env = MetaWorldPointCloudEnv(task, render_mode=None)
    try:
        obs, _ = env.reset(seed=2)
        for _ in range(30):  # the arm among the objects
            obs, *_ = env.step(env.expert_action())
        cloud = obs["pointcloud"]
        centre, best = surface_errors(env, cloud)
        assert (centre <= 1e-3).mean() >= 0.98, np.sort(centre)[-10:]
        assert best.max() <= 5e-3, np.sort(best)[-5:]
        moved, _ = surface_errors(env, cloud + np.float32([0.0, 0.0, 0.01]))
        assert (moved <= 1e-3).mean() < 0.8
    finally:
        env.close()


def test_a_camera_on_the_hand_is_followed():
    """``behindGripper`` rides on the hand: each cloud is made from where the camera is now."""
    env = MetaWorldPointCloudEnv("push", render_mode=None, cameras=("behindGripper",), num_points=128)
    try:
        env.reset(seed=0)
        for _ in range(20):
            obs, *_ = env.step([0.5, 0.5, 0.0, -1.0])
        centre, best = surface_errors(env, obs["pointcloud"], camera="behindGripper")
        assert (centre <= 1e-3).mean() >= 0.98 and best.max() <= 5e-3
    finally:
        env.close()


def test_the_goal_sphere_is_in_the_cloud():
    """The only place a policy sees a push task's goal: Meta-World's goal site, drawn as DP3's
    renderer draws it; ``draw_sites=False`` leaves geometry only."""
    with_sites = MetaWorldPointCloudEnv("push", render_mode=None)
    without = MetaWorldPointCloudEnv("push", render_mode=None, draw_sites=False)
    try:
        for seed in (0, 1):
            cloud = with_sites.reset(seed=seed)[0]["pointcloud"]
            goal = with_sites.unwrapped_metaworld.data.site("goal").xpos.copy()  # a 2 cm sphere
            assert (np.linalg.norm(cloud - goal, axis=1) < 0.025).sum() >= 3
            cloud = without.reset(seed=seed)[0]["pointcloud"]
            assert (np.linalg.norm(cloud - goal, axis=1) < 0.025).sum() == 0
    finally:
        with_sites.close()
        without.close()


def test_table_clearance_raises_the_crop_floor_and_colour_rides_along():
    env = MetaWorldPointCloudEnv(
        "assembly", render_mode=None, table_clearance=0.05, use_color=True, num_points=256
    )
    try:
        cloud = env.reset(seed=0)[0]["pointcloud"]
        assert cloud.shape == (256, 6) and cloud[:, 2].min() >= 0.05 - 1e-6
        assert (cloud[:, 3:] >= 0).all() and (cloud[:, 3:] <= 1).all() and cloud[:, 3:].std() > 0.01
        assert env.observation_space["pointcloud"].low[:, 2].min() >= 0.05 - 1e-6
    finally:
        env.close()


def test_random_sampling_and_a_voxel_grid_are_seeded_too():
    env = MetaWorldPointCloudEnv(
        "hammer", render_mode=None, sampling="random", voxel_size=0.01, num_points=128
    )
    try:
        first = env.reset(seed=3)[0]["pointcloud"]
        np.testing.assert_array_equal(env.reset(seed=3)[0]["pointcloud"], first)
        assert in_crop(first).all() and len(np.unique(first, axis=0)) == 128
    finally:
        env.close()


# ---------------------------------------------------------------------- actions and episodes


@pytest.fixture(scope="module")
def drawer():
    env = MetaWorldPointCloudEnv("drawer-open", num_points=64, video_size=(96, 128))
    yield env
    env.close()


def test_gymnasium_env_checker_passes(drawer):
    from gymnasium.utils.env_checker import check_env

    check_env(drawer, skip_render_check=False)


def test_bad_actions_raise_before_they_are_used(drawer):
    drawer.reset(seed=0)
    before = drawer.metaworld_observation
    for shape in ((2, 2), (3,), (5,), (1, 1, 4)):  # (2, 2) has 4 values, but is no action
        with pytest.raises(ValueError, match=r"action must be \(4,\).*got shape"):
            drawer.step(np.zeros(shape))
    with pytest.raises(ValueError, match="NaN"):
        drawer.step(np.array([0.0, np.nan, 0.0, 0.0]))
    np.testing.assert_array_equal(drawer.metaworld_observation, before)  # nothing moved
    drawer.step(np.zeros((1, 4)))  # a batch of one is an action


def test_actions_are_clipped_to_the_action_space(drawer):
    drawer.reset(seed=0)
    clipped = drawer.step([1.0, -1.0, 1.0, 1.0])[0]
    drawer.reset(seed=0)
    beyond = drawer.step([7.0, -3.0, 2.0, 9.0])[0]
    np.testing.assert_array_equal(beyond["agent_pos"], clipped["agent_pos"])


def test_success_terminates_and_stays(drawer):
    """From the first successful step on: terminated and ``is_success`` (a success at any step
    counts, as in DP3's protocol)."""
    obs, _ = drawer.reset(seed=1)
    steps = 0
    terminated = False
    while not terminated and steps < 200:
        obs, reward, terminated, truncated, info = drawer.step(drawer.expert_action())
        steps += 1
    assert terminated and info["is_success"] is True and not truncated and steps < 150
    _, _, terminated, _, info = drawer.step(np.zeros(4))  # the drawer may close again: still a success
    assert terminated and info["is_success"] is True
    assert drawer.reset(seed=1)[1]["is_success"] is False


def test_the_registered_id_makes_a_time_limited_env_with_upright_videos():
    env = gym.make(gym_id("drawer-open"), num_points=32, episode_steps=3)
    try:
        assert env.spec.id == "lerobot_pointflowmatch/MetaWorld-drawer-open-v3"
        assert env.get_wrapper_attr("_max_episode_steps") == 3
        env.reset(seed=0)
        results = [env.step(np.zeros(4, dtype=np.float32)) for _ in range(3)]
        assert [r[3] for r in results] == [False, False, True] and not any(r[2] for r in results)
        frame = env.render()
        assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
        # Right side up: no surface behind the top rows (beyond the table, the background), the
        # table and floor fill the bottom rows.
        background = (frame == VIDEO_BACKGROUND).all(-1)
        assert background[:32].mean() > 0.5 and background[-32:].mean() < 0.05
        assert env.metadata["render_fps"] == 80 and isinstance(env.metadata["render_fps"], int)
    finally:
        env.close()


def test_video_frames_in_the_observation(drawer):
    env = MetaWorldPointCloudEnv(
        "drawer-open",
        num_points=32,
        video_size=(48, 64),
        video_in_observation=True,
        cloud_key="environment_state",
    )
    try:
        obs, _ = env.reset(seed=0)
        assert list(obs["pixels"]) == ["corner2"] and obs["pixels"]["corner2"].shape == (48, 64, 3)
        np.testing.assert_array_equal(obs["pixels"]["corner2"], env.render())
        assert obs["environment_state"].shape == (32, 3) and "pointcloud" not in obs
        assert env.observation_space.contains(obs)
    finally:
        env.close()
    with pytest.raises(ValueError, match="taken"):
        MetaWorldPointCloudEnv("drawer-open", cloud_key="agent_pos")


def test_video_frames_past_video_episodes_are_black():
    env = MetaWorldPointCloudEnv(
        "drawer-open", num_points=32, video_size=(48, 64), video_in_observation=True, video_episodes=2
    )
    try:
        for _ in range(2):
            obs, _ = env.reset(seed=0)
            assert obs["pixels"]["corner2"].any()
        obs, _ = env.reset(seed=0)  # episode 3
        frame = obs["pixels"]["corner2"]
        assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and not frame.any()
        assert not env.render().any() and env.observation_space.contains(obs)
    finally:
        env.close()
    with pytest.raises(ValueError, match="video_episodes"):
        MetaWorldPointCloudEnv("drawer-open", video_episodes=-2)


def test_a_mapping_of_cloud_settings_fills_in_the_metaworld_defaults():
    env = MetaWorldPointCloudEnv("reach", cloud={"num_points": 48}, render_mode=None)
    try:
        assert (
            env.cloud.cameras == ("corner2",) and env.cloud.num_points == 48 and env.cloud.sampling == "fps"
        )
        assert env.reset(seed=0)[0]["pointcloud"].shape == (48, 3)
    finally:
        env.close()
    with pytest.raises(ValueError, match="Unknown Meta-World task"):
        MetaWorldPointCloudEnv("fold-laundry")
