"""Command line: argument parsing only; the work is in the library."""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading

from .capture.notes import collected, print_collected
from .commands import COMMANDS
from .errors import GPUError, InputError, printable


class _Parser(argparse.ArgumentParser):
    """argparse with the project's error contract: one line, exit code 2 (the
    usage block stays behind --help)."""

    def error(self, message: str):
        message = message.removeprefix("argument ")  # "--method: ...", as the scene checks say it
        self.exit(2, f"deltafield: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="deltafield", description="Delta Light Propagation Volumes for mixed reality")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        # A command that cannot be imported is a broken install: let it fail loudly.
        module = importlib.import_module(f"deltafield.commands.{name}_cmd")
        command = sub.add_parser(name, help=module.HELP)
        module.add_arguments(command)
        command.set_defaults(_module=module)
    return parser


def _terminated(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already printed as one line
        return int(exc.code or 0)
    # SIGTERM takes the same way out as Ctrl-C: temporaries removed, one line, 130.
    previous = signal.signal(signal.SIGTERM, _terminated) if threading.current_thread() is threading.main_thread() \
        else None
    # Python warnings (ours and libraries') become one line each, after the command's own output.
    with collected() as caught:
        try:
            return int(args._module.run(args) or 0)
        except (InputError, GPUError) as exc:
            # Bad input is one line: the warnings raised on the way to it are dropped.
            caught.clear()
            print(f"deltafield: error: {printable(exc)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print_collected(caught)
            caught.clear()
            print("deltafield: interrupted; nothing was written", file=sys.stderr)
            return 130
        finally:
            print_collected(caught)
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
