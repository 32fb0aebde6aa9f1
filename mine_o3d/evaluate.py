"""``python -m mine_o3d.evaluate``: :mod:`mine_o3d.cli.evaluate`."""

from .cli.evaluate import main

if __name__ == "__main__":
    raise SystemExit(main())
