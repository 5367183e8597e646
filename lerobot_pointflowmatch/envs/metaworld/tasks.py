"""The 50 Meta-World v3 tasks (MT50) by name, with a one-line instruction and the expert each
ships, readable without importing ``metaworld`` (the gym ids and the EnvConfig use them on
plugin import).

Names are Meta-World's own (``drawer-open-v3``); :func:`canonical_task` also takes them
without the version (``drawer-open``). ``tests/envs/metaworld_env/test_metaworld_config.py`` checks this
table against the installed ``metaworld`` (same 50 names, every expert class present).
"""

from __future__ import annotations

VERSION = "v3"

# Meta-World 3.0.0's MT50, in its own order (metaworld.env_dict.ALL_V3_ENVIRONMENTS), with
# an instruction for language-conditioned policies (lerobot-eval passes it as the task).
INSTRUCTIONS: dict[str, str] = {
    "assembly-v3": "Pick up the nut and place it onto the peg.",
    "basketball-v3": "Pick up the ball and dunk it into the basket.",
    "bin-picking-v3": "Pick the puck out of one bin and place it into the other bin.",
    "box-close-v3": "Pick up the lid and close the box with it.",
    "button-press-topdown-v3": "Press the button down from above.",
    "button-press-topdown-wall-v3": "Press the button down from above, past a wall.",
    "button-press-v3": "Press the button in from the front.",
    "button-press-wall-v3": "Press the button in from the front, past a wall.",
    "coffee-button-v3": "Press the coffee machine's button.",
    "coffee-pull-v3": "Pull the mug out from under the coffee machine.",
    "coffee-push-v3": "Push the mug under the coffee machine.",
    "dial-turn-v3": "Turn the dial half a turn.",
    "disassemble-v3": "Pick the nut up off the peg.",
    "door-close-v3": "Close the door on its hinge.",
    "door-lock-v3": "Turn the lock on the door to lock it.",
    "door-open-v3": "Open the door on its hinge.",
    "door-unlock-v3": "Turn the lock on the door to unlock it.",
    "hand-insert-v3": "Put the gripper into the hole.",
    "drawer-close-v3": "Push the drawer closed.",
    "drawer-open-v3": "Pull the drawer open.",
    "faucet-open-v3": "Turn the faucet handle counter-clockwise.",
    "faucet-close-v3": "Turn the faucet handle clockwise.",
    "hammer-v3": "Pick up the hammer and drive the nail into the wall.",
    "handle-press-side-v3": "Press the handle down from the side.",
    "handle-press-v3": "Press the handle down.",
    "handle-pull-side-v3": "Pull the handle up from the side.",
    "handle-pull-v3": "Pull the handle up.",
    "lever-pull-v3": "Pull the lever a quarter turn.",
    "pick-place-wall-v3": "Pick up the puck, carry it past the wall and place it at the goal.",
    "pick-out-of-hole-v3": "Pick the puck up out of the hole.",
    "pick-place-v3": "Pick up the puck and place it at the goal.",
    "plate-slide-v3": "Slide the plate into the cabinet.",
    "plate-slide-side-v3": "Slide the plate sideways into the cabinet.",
    "plate-slide-back-v3": "Slide the plate out of the cabinet.",
    "plate-slide-back-side-v3": "Slide the plate sideways out of the cabinet.",
    "peg-insert-side-v3": "Pick up the peg and insert it sideways into the hole.",
    "peg-unplug-side-v3": "Pull the peg sideways out of the hole.",
    "soccer-v3": "Push the ball into the goal.",
    "stick-push-v3": "Pick up the stick and push the box to the goal with it.",
    "stick-pull-v3": "Pick up the stick and pull the box to the goal with it.",
    "push-v3": "Push the puck to the goal.",
    "push-wall-v3": "Push the puck past the wall to the goal.",
    "push-back-v3": "Push the puck back toward the robot, to the goal.",
    "reach-v3": "Move the gripper to the goal.",
    "reach-wall-v3": "Move the gripper past the wall to the goal.",
    "shelf-place-v3": "Pick up the puck and place it on the shelf.",
    "sweep-into-v3": "Sweep the puck into the hole.",
    "sweep-v3": "Sweep the puck off the table.",
    "window-open-v3": "Slide the window open.",
    "window-close-v3": "Slide the window closed.",
}
TASKS: tuple[str, ...] = tuple(INSTRUCTIONS)

# Expert class names in metaworld.policies that do not follow Sawyer<CamelCase>V3Policy.
_EXPERT_EXCEPTIONS = {"peg-insert-side-v3": "SawyerPegInsertionSideV3Policy"}


def canonical_task(name: str) -> str:
    """``drawer-open`` or ``drawer-open-v3`` -> ``drawer-open-v3``; an unknown name is a
    ValueError that lists the known ones."""
    task = name if name.endswith(f"-{VERSION}") else f"{name}-{VERSION}"
    if task not in INSTRUCTIONS:
        raise ValueError(
            f"Unknown Meta-World task {name!r}; choose one of {sorted(TASKS)} "
            f"(the '-{VERSION}' may be left off)."
        )
    return task


def expert_class_name(task: str) -> str:
    """The class in ``metaworld.policies`` of the task's scripted expert
    (``drawer-open-v3`` -> ``SawyerDrawerOpenV3Policy``)."""
    task = canonical_task(task)
    base = task.removesuffix(f"-{VERSION}")
    return _EXPERT_EXCEPTIONS.get(task, f"Sawyer{''.join(p.title() for p in base.split('-'))}V3Policy")


# The benchmark's tasks (pfm-benchmark --suite metaworld): 12 spanning DP3's difficulty groups
# (from Seo et al.), with DP3's and image Diffusion Policy's published success (%, mean +- std
# over 3 seeds; DP3's appendix table, Ze et al., RSS 2024): {group: {task: (DP3, Diffusion Policy)}}.
PUBLISHED_BY_GROUP: dict[str, dict[str, tuple[tuple[float, float], tuple[float, float]]]] = {
    "easy": {
        "drawer-open-v3": ((100, 0), (93, 3)),
        "door-open-v3": ((99, 1), (98, 3)),
        "button-press-topdown-v3": ((100, 0), (98, 1)),
        "dial-turn-v3": ((66, 1), (63, 10)),
        "handle-pull-side-v3": ((85, 3), (23, 17)),
    },
    "medium": {
        "hammer-v3": ((76, 4), (15, 6)),
        "coffee-pull-v3": ((87, 3), (34, 7)),
        "sweep-v3": ((96, 3), (18, 8)),
    },
    "hard": {"assembly-v3": ((99, 1), (15, 1)), "push-v3": ((51, 3), (30, 3))},
    "very hard": {"stick-push-v3": ((97, 4), (63, 3)), "disassemble-v3": ((69, 4), (43, 7))},
}
# task -> (group, DP3, Diffusion Policy)
PUBLISHED = {
    task: (group, *numbers) for group, tasks in PUBLISHED_BY_GROUP.items() for task, numbers in tasks.items()
}
BENCHMARK_TASKS: tuple[str, ...] = tuple(PUBLISHED)
