"""The one exception type that means "the user's input is wrong" (exit code 2 at the CLI)."""


class InputError(ValueError):
    """Bad user input: a malformed plan, a wrong config value, a foreign log, bad weights.

    The message is one line that names the problem and, where possible, the fix.
    """
