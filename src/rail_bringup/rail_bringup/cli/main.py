"""Entry point of the ``railmon`` command line (``railmon <verb> ...``).

Mirrors ros2cli's front end: an argparse tree of verbs, each a module exposing
``add_parser(subparsers) -> None`` whose parser sets ``func=callable(args) -> int | str``.
A returned string is an error message: it goes to stderr and the exit status is 1 (as
``sys.exit(str)`` in ros2cli). KeyboardInterrupt exits with SIGINT (2), rclpy's
ExternalShutdownException with SIGTERM (15). Standard output is line-buffered so piped output
(``railmon topic echo ... | grep``) appears message by message.
"""
from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from collections.abc import Sequence

#: Verb modules that are always present.
CORE_VERBS = ('run', 'topic', 'bag')
#: Verb modules added by other parts of the project; registered when they import.
OPTIONAL_VERBS = ('demo', 'dataset', 'train', 'evaluate')


class ExternalShutdown(Exception):
    """Raised in the main thread by SIGTERM (rclpy's ExternalShutdownException in ros2cli)."""


def _raise_external_shutdown(_signum: int, _frame: object) -> None:
    raise ExternalShutdown()


def _load_verb(name: str, optional: bool):
    module_name = f'rail_bringup.cli.{name}'
    try:
        return importlib.import_module(module_name)
    except ImportError as exc:
        # Only a missing verb module itself is skipped; a broken import inside it is an error.
        if optional and getattr(exc, 'name', None) == module_name:
            return None
        raise


def build_parser() -> argparse.ArgumentParser:
    """Return the ``railmon`` argument parser with every available verb registered."""
    parser = argparse.ArgumentParser(
        prog='railmon',
        description='railmon: railway condition monitoring on ROS 2 '
                    '(ros2cli-like run, topic and bag tools)')
    parser.add_argument('--use-python-default-buffering', action='store_true',
                        help='Do not force line buffering of stdout')
    subparsers = parser.add_subparsers(dest='verb', metavar='<verb>')
    for name in CORE_VERBS:
        _load_verb(name, optional=False).add_parser(subparsers)
    for name in OPTIONAL_VERBS:
        module = _load_verb(name, optional=True)
        if module is not None:
            module.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int | str:
    """Run ``railmon`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.use_python_default_buffering:
        try:
            sys.stdout.reconfigure(line_buffering=True)
        except AttributeError:  # stdout replaced by an object without reconfigure
            pass
    func = getattr(args, 'func', None)
    if func is None:
        # `railmon` or `railmon topic` alone: show the help of the deepest parser reached.
        (getattr(args, '_parser', None) or parser).print_help()
        return 0
    in_main_thread = threading.current_thread() is threading.main_thread()
    if in_main_thread:
        previous = signal.signal(signal.SIGTERM, _raise_external_shutdown)
        # Ctrl-C / SIGINT stops the verb also when railmon was started as a background job of a
        # script, which inherits SIGINT as ignored (Python then keeps it ignored).
        previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        rc = func(args)
    except KeyboardInterrupt:
        return int(signal.SIGINT)
    except ExternalShutdown:
        return int(signal.SIGTERM)
    except Exception as exc:  # noqa: BLE001 - map rclpy's shutdown and RuntimeError like ros2cli
        if type(exc).__name__ == 'ExternalShutdownException':
            return int(signal.SIGTERM)
        if isinstance(exc, RuntimeError):
            return str(exc)
        raise
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)
            signal.signal(signal.SIGINT, previous_int)
    return rc if rc is not None else 0


def console_main() -> None:
    """Console-script wrapper: exit with :func:`main`'s status (a string goes to stderr)."""
    sys.exit(main())


if __name__ == '__main__':
    console_main()
