"""``python -m mine_o3d.map``: :mod:`mine_o3d.cli.map`."""

from .cli.map import main

if __name__ == "__main__":
    raise SystemExit(main())
