"""Exit codes of ``arm-kinematics`` and the error its commands raise for bad arguments."""

EXIT_OK = 0
EXIT_FAILED = 1     # no solution, no answer in time, a failed request
EXIT_USAGE = 2      # bad arguments or a bad file (the message names it)
EXIT_INTERRUPTED = 130  # Ctrl-C, as a shell reports SIGINT


class UsageError(Exception):
    """A command-line value is invalid; the message names it."""
