"""The `trampoline` command: one entry point, one module per subcommand.

Each subcommand module in :mod:`trampoline_quadruped.cli` exposes
``register(subparsers)`` which adds its parser and sets ``func`` (taking the parsed
``argparse.Namespace`` and returning an exit code).
"""
import argparse
import importlib
import sys

from ..ros import dds_profile

# Subcommand modules, in the order `trampoline --help` lists them.
SUBCOMMANDS = ('run', 'bag', 'analysis', 'experiments', 'servo', 'params', 'bench', 'push',
               'faults')

# The Dask cluster tools (docs/SCALING.md), listed after those.
CLUSTER_SUBCOMMANDS = ('sweep', 'identify')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='trampoline',
        description='Quadruped hopping and bounding on a trampoline: run, record, analyse.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name in SUBCOMMANDS + CLUSTER_SUBCOMMANDS:
        try:
            module = importlib.import_module(f'trampoline_quadruped.cli.{name}')
        except ModuleNotFoundError as exc:
            if exc.name == f'trampoline_quadruped.cli.{name}':
                continue  # subcommand not part of this build
            raise
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    # before any subcommand starts rclpy: the package's Fast DDS profile (ros/dds_profile)
    if not dds_profile.apply_or_report('trampoline'):
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
