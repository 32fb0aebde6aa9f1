"""``python -m mine_o3d.stats``: :mod:`mine_o3d.cli.stats`."""

from .cli.stats import main

if __name__ == "__main__":
    raise SystemExit(main())
