"""Reference builds spread over Dask distributed workers (``references build --scheduler/--workers``).

A build is a sequence of batches per (scene, AOV); each batch is two independent
half-estimates (:class:`~rtcompare.reference.render.HalfTask`, seeded by
:func:`~rtcompare.reference.render.batch_seed`), and an adaptive colour build starts with
a pilot pair. The client runs :func:`~rtcompare.reference.render.render_reference` as a
local build does — choosing every batch's size and seeds from the floors measured so far,
merging the halves and writing the store — and only the rendering of each task goes to a
worker. The same tasks therefore give the same image (within float summation order) and
the two halves stay independent, wherever they ran. Scenes are built concurrently, one
client thread each, so that a cluster has more than two tasks to work on.

Workers load the scene themselves, from the path the client loaded it from (absolute; a
built-in scene by its name): they need the same files at the same path — a shared
filesystem, or the same checkout at the same path on every machine — and the same
rtcompare, Mitsuba and usd-core. A worker that cannot load the scene, or loads a scene
whose content hash differs from the client's, fails the build with one line naming the
worker and the file.
"""

from __future__ import annotations

import contextlib
import os
import socket
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from ..errors import SceneError, SettingsError
from ..settings import RenderSettings
from .render import HalfTask

# Seconds the client waits for a scheduler to answer before --scheduler is refused.
CONNECT_TIMEOUT_S = 10


@dataclass(frozen=True)
class SceneSpec:
    """What a worker needs to rebuild the client's Mitsuba scene.

    Attributes
    ----------
    source : str
        A built-in scene's name or an absolute USD path, as given to ``load_scene``.
    rig : str
        ``auto``, ``none`` or an absolute USD path.
    subdiv_level : int or None
    content_hash : str
        The client's :meth:`Scene.content_hash`; a worker's must match.
    width, height : int, pixels
    variant : str
        The client's Mitsuba variant (the worker renders with the same one).
    """

    source: str
    rig: str
    subdiv_level: int | None
    content_hash: str
    width: int
    height: int
    variant: str


def scene_spec(name_or_path: str, scene, width: int, height: int, *, rig: str = "auto", subdiv_level: int | None = None) -> SceneSpec:
    """The :class:`SceneSpec` of a scene the client loaded from ``name_or_path``."""
    from .backend import init_mitsuba

    def absolute(p: str) -> str:
        return str(Path(p).resolve()) if Path(p).suffix else p

    return SceneSpec(absolute(str(name_or_path)), absolute(str(rig)), subdiv_level, scene.content_hash(), int(width), int(height), init_mitsuba())


class WorkerSceneError(RuntimeError):
    """A worker could not load or convert the scene (its message is the one line shown)."""


_CACHE: dict[SceneSpec, object] = {}
_CACHE_LOCK = threading.Lock()


def _worker_scenes(spec: SceneSpec):
    """The worker process's Mitsuba conversion of ``spec`` (loaded once per process)."""
    with _CACHE_LOCK:
        ms = _CACHE.get(spec)
        if ms is not None:
            return ms
        host = socket.gethostname()
        try:
            from . import backend

            if "variant" not in backend._state:
                os.environ["RTCOMPARE_MITSUBA_VARIANT"] = spec.variant
            variant = backend.init_mitsuba()
            if variant != spec.variant:
                raise WorkerSceneError(f"worker {host}: runs Mitsuba variant {variant}, the client {spec.variant}")
            from ..scene import load_scene
            from .convert import to_mitsuba

            extra = {} if spec.subdiv_level is None else {"subdiv_level": spec.subdiv_level}
            scene = load_scene(spec.source, rig=spec.rig, **extra)
            if scene.content_hash() != spec.content_hash:
                raise WorkerSceneError(
                    f"worker {host}: {spec.source} is not the client's scene (content hash differs); "
                    "workers need the same files at the same path and the same rtcompare")
            ms = to_mitsuba(scene, spec.width, spec.height)
        except WorkerSceneError:
            raise
        except Exception as exc:  # anything that stops the load is the worker's missing scene
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise WorkerSceneError(
                f"worker {host}: cannot load scene {spec.source} ({reason}); workers need the scene files "
                "at the same path as the client (shared filesystem or the same checkout path)") from None
        _CACHE[spec] = ms
        return ms


def render_task(spec: SceneSpec, settings: RenderSettings, task: HalfTask) -> dict:
    """Worker side: render one half-estimate of the client's scene (see :func:`render_half`)."""
    return task.render(_worker_scenes(spec), settings)


def dask_runner(client, spec: SceneSpec, settings: RenderSettings) -> Callable[[list[HalfTask]], list[dict]]:
    """A runner for :func:`render_reference` that renders each task on a Dask worker.

    Raises
    ------
    SceneError
        A worker could not load the scene (one line naming the worker and the file).
    """

    def run(tasks: list[HalfTask]) -> list[dict]:
        futures = [client.submit(render_task, spec, settings, t, pure=False) for t in tasks]
        try:
            return client.gather(futures)
        except WorkerSceneError as exc:
            raise SceneError(str(exc)) from None
        finally:
            for f in futures:
                f.release()

    return run


@contextlib.contextmanager
def cluster(scheduler: str | None = None, workers: int | None = None) -> Iterator[object]:
    """A ``distributed.Client`` on ``scheduler`` or on a local cluster of ``workers`` processes.

    Raises
    ------
    SettingsError
        The scheduler cannot be reached (one line naming ``--scheduler``).
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SettingsError(
                f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({reason}); "
                "start one with 'dask scheduler' and pass its tcp://HOST:PORT") from None
        try:
            yield client
        finally:
            client.close()
        return
    # One thread per worker process: Dr.Jit already uses every core of its machine.
    local = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(local, set_as_default=False)
    try:
        yield client
    finally:
        client.close()
        local.close()
