"""Command-line subcommands, one module each (``<name>_cmd.py``) with ``HELP``,
``add_arguments(parser)`` and ``run(args) -> exit code``; they parse and print,
the work is in the library. ``COMMANDS`` is their order in ``--help``."""

COMMANDS = ("demo", "render", "bench", "probe", "track", "reference", "compare", "sequence", "video", "view")
