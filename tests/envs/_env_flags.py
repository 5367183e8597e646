"""What lerobot-eval's draccus makes of ``--env.*`` flags, for the recording tests of both suites."""

from __future__ import annotations


def parse_env_flags(flags: list[str]):
    """The env config ``--env.type=<t> --env.<field>=...`` parse into (the type picks the class,
    as in LeRobot's CLI)."""
    import draccus
    from lerobot.envs.configs import EnvConfig

    import lerobot_pointflowmatch  # noqa: F401  (registers the plugin's env types)

    kind = flags[0].removeprefix("--env.type=")
    assert kind != flags[0], f"the first flag must be --env.type, got {flags[0]}"
    return draccus.parse(
        EnvConfig.get_choice_class(kind), args=["--" + f.removeprefix("--env.") for f in flags[1:]]
    )
