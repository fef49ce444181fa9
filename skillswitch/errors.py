"""The one error type a user's input can cause.

Raised for an unknown task or skill name, an unknown config key, an
out-of-range value, or a missing/corrupt file; the CLI prints it as one line.
"""


class SkillswitchError(ValueError):
    """A problem with what the user asked for, with a message naming it."""
