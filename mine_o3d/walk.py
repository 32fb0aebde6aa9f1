"""``python -m mine_o3d.walk``: :mod:`mine_o3d.cli.walk`."""

from .cli.walk import main

if __name__ == "__main__":
    raise SystemExit(main())
