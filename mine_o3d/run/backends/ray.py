"""Frames made by Ray actors: the same units of work, for more than one
machine (``--backend ray``; OUT's parent must then be a shared filesystem).

Each actor holds one scene at a time, as a local helper process does, and is
replaced after HELPER_FRAMES frames (the renderer's long-run limits). Without
a connected cluster, a local one of ``workers`` CPUs is started. Actors may run
on other machines, so they do not hold the staging directory's lock: the run
that started them does, while they work.
"""

from __future__ import annotations

from ...core.errors import OutputError
from .base import Job, Unit, max_processes, positive_workers, split_units, usable_cores

CHUNK_FRAMES = 25  # frames per task
HELPER_FRAMES = 5000  # frames an actor makes before a fresh one takes over


def create(workers, *, rgb: bool) -> RayBackend:
    workers = positive_workers(workers)
    return RayBackend(usable_cores() if workers == "auto" else workers)


class _Maker:
    """A Ray actor: makes units of one run, one scene at a time."""

    def __init__(self, data: dict, tmp: str, config_path, key: str, products: tuple = ()):
        from pathlib import Path

        from ...config import parse_config
        from ...products import resolve
        from ..work import WorkCache

        self.cache = WorkCache(parse_config(data, config_path or "<config>"), config_path, threads=1,
                               extra=resolve(products))
        self.tmp, self.key = Path(tmp), key

    def make(self, v: int, frames: list[int]) -> dict:
        return self.cache.get(v).make_frames(self.tmp, frames, self.key)


class RayBackend:
    def __init__(self, processes: int):
        self.processes = processes

    def check(self, cfg) -> None:
        """Ray is there, and ``workers`` is no more than the cluster's CPUs
        (or, for the local cluster this run would start, this machine's bound)."""
        ray = self._ray()
        if ray.is_initialized():
            limit, where = int(ray.cluster_resources().get("CPU", 0)), "the connected Ray cluster's CPUs"
        else:
            limit, where = max_processes(), "what this machine can hold (cores and memory)"
        if self.processes > max(limit, 1):
            raise OutputError(f"--workers {self.processes}: at most {max(limit, 1)} Ray actors here ({where}); "
                              "use --workers auto or a smaller number")

    @staticmethod
    def _ray():
        try:
            import ray
        except ImportError:
            raise OutputError("backend 'ray' needs Ray: pip install 'mine_o3d[ray]' (or ray), "
                              "or use --backend local") from None
        return ray

    def make(self, job: Job, todo: list[Unit], on_frames, built=None):
        ray = self._ray()
        if not ray.is_initialized():
            ray.init(num_cpus=self.processes, include_dashboard=False, log_to_driver=False, configure_logging=False)
        actor = ray.remote(num_cpus=1)(_Maker)
        units = split_units(todo, CHUNK_FRAMES)
        args = (job.data, str(job.tmp), job.config_path, job.key, job.products)
        idle: list = []  # [actor, frames it has made]
        busy: dict = {}  # ref → [actor, frames it has made]
        nxt = 0
        while nxt < len(units) or busy:
            while nxt < len(units) and len(busy) < self.processes:
                slot = idle.pop() if idle else [actor.remote(*args), 0]
                busy[slot[0].make.remote(*units[nxt])] = slot
                nxt += 1
            done, _ = ray.wait(list(busy), num_returns=1)
            slot = busy.pop(done[0])
            res = ray.get(done[0])
            on_frames(res["frames"])
            slot[1] += res["frames"]
            if slot[1] >= HELPER_FRAMES:
                ray.kill(slot[0])
            else:
                idle.append(slot)
            yield res
        for slot in idle:
            ray.kill(slot[0])
