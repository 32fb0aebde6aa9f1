"""CLI: ``python -m mine_o3d.export FORMAT OUT --out DIR [--scene S] [--overwrite]`` writes one scene of
dataset OUT as a ROS 2 bag (``rosbag``, MCAP storage), in KITTI's odometry layout (``kitti``), as a COLMAP
text model (``colmap``), as nerfstudio / instant-ngp's transforms.json (``transforms``) or in BOP's format
(``bop``: 6D poses, models, masks) into DIR, outside the dataset (mine_o3d/mapping/exports.py). Exit status 2
on bad input, with nothing written."""

from __future__ import annotations

import sys
from pathlib import Path

from ..mapping.exports import FORMATS, export
from .common import OneLineParser, one_line_errors


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m mine_o3d.export", description=__doc__.split("\n\n")[0])
    p.add_argument("format", choices=FORMATS, help="rosbag, kitti, colmap, transforms or bop")
    p.add_argument("dataset", metavar="OUT", help="a dataset written by python -m mine_o3d.walk")
    p.add_argument("--out", required=True, help="the folder to write (outside the dataset)")
    p.add_argument("--scene", default=None, help="scene to export (default: the first, scene_000)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier export in --out")
    args = p.parse_args(argv)

    def body() -> int:
        print(export(args.format, Path(args.dataset), Path(args.out), args.scene, args.overwrite))
        return 0

    return one_line_errors(body)


if __name__ == "__main__":
    sys.exit(main())
