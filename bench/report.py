"""Writing a bench's figures into docs/performance.md.

Each measuring bench owns one block of that page, between
``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->``, and replaces only that
block, so the page's prose and the other benches' tables stay as they are and
no figure there is typed by hand. Every block opens with the command that
produced it, the machine, Open3D's version and the date.
"""

from __future__ import annotations

import datetime
import fcntl
import os
import platform
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PERFORMANCE_MD = ROOT / "docs" / "performance.md"
TITLE = "# Performance\n"


def command_line() -> str:
    """The command that is running, as a reader would retype it from the repository root."""
    script = Path(sys.argv[0]).resolve()
    try:
        script = script.relative_to(ROOT)
    except ValueError:
        pass
    return shlex.join(["python", str(script), *sys.argv[1:]])


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (the platform's name where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance() -> str:
    """One line: the command, the machine, Open3D's version and today's date."""
    import open3d

    return (f"`{command_line()}` — {os.cpu_count()} cores ({cpu_model()}, {platform.machine()}), "
            f"Python {platform.python_version()}, Open3D {open3d.__version__}, {datetime.date.today().isoformat()}")


def replace_block(text: str, name: str, markdown: str) -> str:
    """``text`` with the block ``name`` holding ``markdown`` (appended when absent)."""
    start, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    block = f"{start}\n{markdown.strip()}\n{end}"
    i = text.find(start)
    j = text.find(end, i + len(start)) if i >= 0 else -1
    if i >= 0 and j < 0:
        raise ValueError(f"{PERFORMANCE_MD.name}: '{start}' has no closing '{end}'; add it or remove the block")
    if i < 0:
        return text.rstrip("\n") + ("\n\n" if text.strip() else "") + block + "\n"
    return text[:i] + block + text[j + len(end):]


def update_section(name: str, markdown: str, path: Path = PERFORMANCE_MD) -> Path:
    """Replace block ``name`` of ``path`` (default docs/performance.md) with
    ``markdown``, creating the file or the block when absent. The file is
    rewritten atomically (a temporary file renamed over it), under a lock on
    its folder so that two benches finishing together both keep their blocks."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        fcntl.flock(dir_fd, fcntl.LOCK_EX)
        old = path.read_text(encoding="utf-8") if path.exists() else TITLE
        new = replace_block(old, name, markdown)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(new)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    finally:
        os.close(dir_fd)  # releases the lock
    return path


def table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def publish(name: str, title: str, body: str, path: Path = PERFORMANCE_MD) -> None:
    """Print ``body`` and write it, under ``title`` and the provenance line, as block ``name``."""
    print(body, flush=True)
    update_section(name, f"{title}\n\n{provenance()}\n\n{body}", path)
    print(f"wrote block '{name}' of {path}")


def fresh_python(code: str, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``code`` (``python -c``; empty: ``args`` alone, e.g. ``-m module``) with ``args`` in a fresh
    interpreter, in the repository root and importing its mine_o3d; ``env``: variables to set (None: to
    remove). Exits with the end of its error output if it fails."""
    environ = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    for name, value in (env or {}).items():
        if value is None:
            environ.pop(name, None)
        else:
            environ[name] = value
    argv = [sys.executable, *(("-c", code) if code else ()), *args]
    res = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, env=environ, check=False)
    if res.returncode:
        raise SystemExit(f"{(code or ' '.join(args)).strip().splitlines()[0]} …: exit {res.returncode}\n"
                         f"{res.stderr[-3000:]}")
    return res


def fresh_json(code: str, *args: str) -> dict:
    """The JSON object that :func:`fresh_python`'s run of ``code`` prints last."""
    import json

    return json.loads(fresh_python(code, *args).stdout.strip().splitlines()[-1])
