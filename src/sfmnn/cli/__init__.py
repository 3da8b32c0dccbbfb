"""The `sfmnn` command. Every subcommand takes --json (one JSON object on stdout) and --quiet (no bar).

One module per command group; each adds its commands to the parser (add_commands)."""

import argparse
import os
import re
import signal
import sys
import threading

from sfmnn.cli import data, evaluate, export, models, navigate, predict, simulate, train
from sfmnn.cli.common import Parser
from sfmnn.errors import SfmnnError
from sfmnn.version import __version__

GROUPS = (simulate, train, models, evaluate, predict, export, navigate)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="sfmnn", description="Pedestrian motion prediction with a Social-Force-Model neural network.")
    parser.add_argument("--version", action="version", version=f"sfmnn {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    def command(name, func, help_text):
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.set_defaults(func=func)
        return p

    for group in GROUPS:
        group.add_commands(command)
    data.add_commands(command, sub)
    return parser


def _terminate(signum, frame):
    """SIGTERM unwinds like Ctrl-C, so atomic writes remove their temporary file."""
    raise KeyboardInterrupt


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush cannot raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout without a file descriptor (replaced in-process)
        pass


POINT_FLAGS = ("--goals", "--walls")  # take 'x,y;x,y' lists, which may start with a minus sign


def _join_point_lists(argv: list[str]) -> list[str]:
    """'--goals -8,3;8,0' -> '--goals=-8,3;8,0': argparse would read a value starting with '-' as a flag."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in POINT_FLAGS and i + 1 < len(argv) and re.match(r"-[0-9.]", argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_join_point_lists(argv))
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if in_main_thread else None
    try:
        code = args.func(args)  # None (success) or the exit code a command chose
    except SfmnnError as exc:
        print(f"sfmnn {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"sfmnn {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # whoever read our output stopped reading (`sfmnn ... | head`): no traceback
        _drop_stdout()
        return 141  # 128 + SIGPIPE, as a shell reports a command killed by it
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
    return code or 0
