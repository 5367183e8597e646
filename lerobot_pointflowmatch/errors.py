"""The exception the plugin's configs raise for an invalid setting."""

from __future__ import annotations

from collections.abc import Sequence


class ConfigError(Exception):
    """A setting of one of the plugin's configs is invalid: the policy's, an objective's, an
    env's or its cloud's. The message is one line that names the field and the fix.

    Deliberately neither a ValueError nor a TypeError: draccus, the parser of LeRobot's CLIs,
    replaces either one raised while it builds a config with "Couldn't instantiate class ...
    using the given arguments", so ``lerobot-train`` and ``lerobot-eval`` would never say what
    is wrong. Any other exception keeps its message: draccus quotes it in the error it raises,
    which LeRobot 0.6+ prints as ``error: ...`` and 0.4.4 as the end of a traceback. One line,
    so that the message is the last line printed.
    """

    @classmethod
    def listing(cls, subject: str, problems: Sequence[str]) -> ConfigError:
        """One error for every problem found, each a sentence: ``Invalid <subject>: <problems>``."""
        return cls(f"Invalid {subject}: " + " ".join(" ".join(p.split()) for p in problems))
