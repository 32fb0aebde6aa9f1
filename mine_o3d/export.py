"""``python -m mine_o3d.export``: :mod:`mine_o3d.cli.export`."""

from .cli.export import main

if __name__ == "__main__":
    raise SystemExit(main())
