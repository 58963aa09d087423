"""The omnifleet command line (`scripts/omnifleet`).

Sub-commands are discovered: every module in this package that defines ``COMMAND`` (its name), ``HELP``
(one line), ``add_arguments(parser)`` and ``run(args) -> int`` becomes ``omnifleet COMMAND``. Modules
import rclpy only inside ``run`` so that ``--help`` and the ROS-free commands stay fast.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys


def _commands() -> dict:
    found = {}
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith('_'):
            continue
        module = importlib.import_module(f'{__name__}.{info.name}')
        name = getattr(module, 'COMMAND', None)
        if name:
            found[name] = module
    return dict(sorted(found.items()))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='omnifleet',
        description='omnifleet: warehouse fleet of kiwi-drive robots (simulation and hardware).')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name, module in _commands().items():
        cmd = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, '_run', None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
