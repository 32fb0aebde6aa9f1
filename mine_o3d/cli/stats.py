"""CLI: ``python -m mine_o3d.stats OUT`` writes OUT/stats/ (per-class
statistics and charts) and OUT/previews/ (mine_o3d.analysis.stats)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..analysis.stats import write_derived
from ..core.errors import OutputError
from ..dataset.outdir import read_manifest
from ..dataset.records import FILE_LIST, file_digest, read_file_list, write_file_list
from .common import OneLineParser, one_line_errors


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m mine_o3d.stats", description="Write OUT/stats/ for a mine_o3d dataset.")
    p.add_argument("out", help="dataset directory written by mine_o3d.walk")
    out = Path(p.parse_args(argv).out)

    def body() -> int:
        manifest = read_manifest(out)
        if manifest is None:
            raise OutputError(f"{out}: not a mine_o3d dataset (no dataset.json written by mine_o3d); pass the --out "
                              "of a walk")
        for sub in ("stats", "previews"):
            if (out / sub).exists() and not (out / sub).is_dir():
                raise OutputError(f"{out / sub}: exists and is not a directory; move it away so that stats can "
                                  f"write {sub}/ there")
        written = write_derived(out)
        listed = read_file_list(out) if FILE_LIST in manifest["files"] else None
        if listed is not None:  # the dataset as a walk with its stats lists it
            write_file_list(out, {**listed, **{rel: file_digest(out / rel) for rel in written}})
        print(f"wrote {', '.join(written) or 'nothing (no label maps)'} into {out}"
              + (f", listed in {FILE_LIST}" if listed is not None else ""))
        return 0

    return one_line_errors(body)


if __name__ == "__main__":
    sys.exit(main())
