"""``python -m service serve|worker ...``: the same as ``frod serve|worker ...``."""

from __future__ import annotations

import sys

from .cli import run_serve, run_worker


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``serve`` and ``worker`` to :mod:`service.cli`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = {"serve": run_serve, "worker": run_worker}
    if not argv or argv[0] not in commands:
        print("usage: python -m service {serve,worker} [options]", file=sys.stderr)
        return 2
    return commands[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
