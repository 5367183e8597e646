"""Look instead of read: a rerun viewer of what the policy sees and plans (``pfm-view``).

For a LeRobotDataset episode, or a live rollout of the simulated Panda (``pfm_sim_panda``) with
a policy checkpoint or the scripted expert, :mod:`~lerobot_pointflowmatch.viz.recording` logs per
time step (timeline ``frame_index``) the depth images in 3D (each under its camera's pinhole and
pose from the calibration file), the RGB images, the point cloud the policy's pre-processor makes,
the crop box, the camera frames, the end effector and the policy's predicted action chunk as a 3D
path; :mod:`~lerobot_pointflowmatch.viz.cli` is the command. See ``recording`` for the entity
tree.

rerun-sdk is an optional dependency (``pip install 'lerobot_policy_pointflowmatch[viz]'``, the
same range as LeRobot's own ``viz`` extra): nothing else in the plugin imports this package.
"""
