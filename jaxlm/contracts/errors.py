"""The one exception type the CLI turns into a clear error line and a non-zero exit."""


class JaxlmError(Exception):
    """Bad input or an impossible option. The message names the problem."""
