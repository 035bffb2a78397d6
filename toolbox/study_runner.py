"""Parallel, resumable execution of study tasks (local process pool or a Dask cluster).

A study is a list of :class:`Task` objects, each with a unique string ``id`` and a picklable
``payload``. :func:`run_tasks` calls ``fn(payload, seed)`` for each task, where ``seed`` is a
:class:`numpy.random.SeedSequence` derived from the study seed and the task id only
(:func:`task_seed`), so results do not depend on the number of workers, on the scheduler, nor
on the order in which tasks finish.

Execution:

* ``scheduler=None``: a local :class:`concurrent.futures.ProcessPoolExecutor` with ``workers``
  processes (default: the number of CPUs). Worker processes are started with one BLAS/OpenMP
  thread each (``OMP_NUM_THREADS=1`` etc.), so that ``workers`` processes use ``workers``
  cores. ``workers=1`` runs the tasks in the calling process.
* ``scheduler="tcp://host:port"``: the tasks are submitted to that Dask ``distributed``
  scheduler through a :class:`distributed.Client`; ``fn`` must be importable on the workers.

Results on disk: every finished task is appended to ``results_path`` as one JSON line
``{"id": ..., "result": ...}`` and flushed (``fsync``) at once, so an interruption, even
``kill -9``, loses only the tasks in flight. With ``resume=True`` the ids already in the file
are skipped and their stored results returned; a last line cut short by the interruption is
discarded. Without ``resume`` an existing file is replaced.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.toolbox.params import ParameterError
from threadpoolctl import threadpool_limits
from tqdm import tqdm

__all__ = [
    "SCHEDULER_TIMEOUT_S",
    "THREAD_VARIABLES",
    "Task",
    "cached_section",
    "check_resume",
    "read_results",
    "run_tasks",
    "task_seed",
]

#: Environment variables that cap a worker's BLAS / OpenMP threads.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class Task:
    """One unit of work: a unique ``id`` and the ``payload`` passed to the task function.

    Examples
    --------
    >>> tasks = [Task(f"gain-{k}", {"gain": k}) for k in (1, 2)]
    >>> tasks[1].id, tasks[1].payload
    ('gain-2', {'gain': 2})
    >>> tasks[0].id = "other"
    Traceback (most recent call last):
    ...
    dataclasses.FrozenInstanceError: cannot assign to field 'id'
    """

    id: str
    payload: Any


def task_seed(seed: int, task_id: str) -> np.random.SeedSequence:
    """Seed of one task: a child of ``SeedSequence(seed)`` keyed by a hash of the task id.

    Examples
    --------
    The same study seed and id give the same random numbers, wherever and whenever the task
    runs; another id or study seed gives others:

    >>> import numpy as np
    >>> draw = lambda seed, task_id: np.random.default_rng(task_seed(seed, task_id)).random()
    >>> draw(7, "a") == draw(7, "a"), draw(7, "a") == draw(7, "b"), draw(7, "a") == draw(8, "a")
    (True, False, False)
    >>> task_seed(7, "a").entropy, len(task_seed(7, "a").spawn_key)
    (7, 4)
    """
    digest = hashlib.sha256(task_id.encode()).digest()
    key = tuple(int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4))
    return np.random.SeedSequence(seed, spawn_key=key)


def read_results(path: Path) -> dict[str, Any]:
    """Results stored in a results file; a truncated last line is ignored.

    Examples
    --------
    A file whose last line an interruption cut short; a missing file holds no results:

    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = Path(tmp.name) / "results.jsonl"
    >>> with path.open("w") as fh:
    ...     print('{"id": "a", "result": 1}', file=fh)
    ...     print('{"id": "b", "result": 2}', file=fh)
    ...     print('{"id": "c", "re', end="", file=fh)
    >>> read_results(path)
    {'a': 1, 'b': 2}
    >>> read_results(path.with_name("missing.jsonl"))
    {}
    >>> tmp.cleanup()
    """
    done: dict[str, Any] = {}
    if not path.exists():
        return done
    with path.open("rb") as fh:
        for line in fh:
            if not line.endswith(b"\n"):
                break  # cut short by an interruption
            entry = json.loads(line)
            done[entry["id"]] = entry["result"]
    return done


def _open_for_append(path: Path, resume: bool) -> Any:
    """Open the results file, dropping a truncated last line when resuming."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not resume or not path.exists():
        return path.open("w", encoding="utf-8")
    data = path.read_bytes()
    keep = data.rfind(b"\n") + 1
    if keep != len(data):
        with path.open("r+b") as fh:
            fh.truncate(keep)
    return path.open("a", encoding="utf-8")


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Set the thread-capping variables while worker processes are started.

    Without them each worker's BLAS starts one thread per core, and the workers' threads
    compete for the cores (several times slower on small matrices).
    """
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update(dict.fromkeys(THREAD_VARIABLES, "1"))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _one_blas_thread(
    fn: Callable[[Any, np.random.SeedSequence], Any], payload: Any, seed: np.random.SeedSequence
) -> Any:
    """Run one task with one BLAS thread, wherever it runs.

    A threaded BLAS sums in another order than a single-threaded one, so without the cap a
    task's result would depend on where it ran (in-process, a pool worker, a Dask worker).
    """
    with threadpool_limits(1):
        return fn(payload, seed)


def _completed_local(
    fn: Callable[[Any, np.random.SeedSequence], Any],
    tasks: Sequence[Task],
    seed: int,
    workers: int,
) -> Iterator[tuple[str, Any]]:
    if workers == 1:
        for task in tasks:
            yield task.id, _one_blas_thread(fn, task.payload, task_seed(seed, task.id))
        return
    # the pool starts its processes lazily, at submission: keep the variables set throughout
    with (
        _single_threaded_children(),
        ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn")
        ) as pool,
    ):
        futures = {
            pool.submit(_one_blas_thread, fn, task.payload, task_seed(seed, task.id)): task.id
            for task in tasks
        }
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            # interrupted (Ctrl-C, or the consumer stopped early): tasks not started are
            # dropped instead of run to completion by the pool's exit
            pool.shutdown(wait=True, cancel_futures=True)


#: Seconds to wait for the Dask scheduler before giving up.
SCHEDULER_TIMEOUT_S = 10


def _completed_dask(
    fn: Callable[[Any, np.random.SeedSequence], Any],
    tasks: Sequence[Task],
    seed: int,
    scheduler: str,
) -> Iterator[tuple[str, Any]]:
    from distributed import Client
    from distributed import as_completed as dask_completed

    try:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, ValueError) as exc:
        raise ParameterError(
            "--scheduler", f"cannot connect to a Dask scheduler at {scheduler!r} ({exc})"
        ) from None
    with client:
        futures = {}
        for task in tasks:
            future = client.submit(
                _one_blas_thread, fn, task.payload, task_seed(seed, task.id),
                key=f"task-{task.id}", pure=False,
            )  # fmt: skip
            futures[future.key] = (task.id, future)
        for future in dask_completed([f for _, f in futures.values()]):
            yield futures[future.key][0], future.result()


def run_tasks(
    fn: Callable[[Any, np.random.SeedSequence], Any],
    tasks: Sequence[Task],
    results_path: str | Path,
    *,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    description: str = "tasks",
) -> dict[str, Any]:
    """Run ``fn(payload, seed)`` for every task, storing each result as it finishes.

    Parameters
    ----------
    fn
        Module-level (picklable) function; its result must be JSON-serialisable.
    tasks
        The tasks; ids must be unique.
    results_path
        JSON-lines file of finished tasks (see the module docstring).
    seed
        Study seed; task ``t`` gets :func:`task_seed` ``(seed, t.id)``.
    workers
        Local worker processes (default: CPU count); ignored with ``scheduler``.
    scheduler
        Address of a Dask distributed scheduler, or ``None`` for the local pool.
    resume
        Skip tasks already in ``results_path`` and keep their results.
    progress
        Show a tqdm progress bar.
    description
        Label of the progress bar.

    Returns
    -------
    dict
        Task id -> result, for every task, in the order of ``tasks``.

    Examples
    --------
    Two tasks in the calling process (``workers=1``); results do not depend on the order of
    the tasks, and a resumed run returns the stored results without calling ``fn``:

    >>> import tempfile
    >>> def draw(payload, seed):
    ...     return payload + int(np.random.default_rng(seed).integers(1000))
    >>> tasks = [Task("a", 0), Task("b", 1000)]
    >>> tmp = tempfile.TemporaryDirectory()
    >>> folder = Path(tmp.name)
    >>> options = dict(seed=7, workers=1, progress=False)
    >>> first = run_tasks(draw, tasks, folder / "results.jsonl", **options)
    >>> list(first), first == run_tasks(draw, tasks[::-1], folder / "other.jsonl", **options)
    (['a', 'b'], True)
    >>> def never(payload, seed):
    ...     raise RuntimeError("not called")
    >>> run_tasks(never, tasks, folder / "results.jsonl", resume=True, **options) == first
    True
    >>> run_tasks(draw, [Task("a", 0), Task("a", 1)], folder / "twice.jsonl", **options)
    Traceback (most recent call last):
    ...
    ValueError: task ids must be unique
    >>> tmp.cleanup()
    """
    ids = [t.id for t in tasks]
    if len(set(ids)) != len(ids):
        raise ValueError("task ids must be unique")
    if workers is not None and (
        isinstance(workers, bool) or int(workers) != workers or workers < 1
    ):
        raise ParameterError("workers", "must be a positive integer")
    path = Path(results_path)
    done = read_results(path) if resume else {}
    todo = [t for t in tasks if t.id not in done]
    workers = workers or os.cpu_count() or 1
    with (
        _open_for_append(path, resume) as out,
        tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc=description,
             disable=not progress) as bar,
    ):  # fmt: skip
        if todo:
            completed = (
                _completed_local(fn, todo, seed, min(workers, len(todo)))
                if scheduler is None
                else _completed_dask(fn, todo, seed, scheduler)
            )
            for task_id, result in completed:
                out.write(json.dumps({"id": task_id, "result": result}) + "\n")
                out.flush()
                os.fsync(out.fileno())
                done[task_id] = result
                bar.update(1)
    return {task_id: done[task_id] for task_id in ids}


def cached_section(
    path: Path, resume: bool, compute: Callable[[], Any], newest_key: str | None = None
) -> Any:
    """A study section's result: read from ``path`` with ``resume``, else computed and written.

    The JSON file is written when the section finishes, so an interrupted study resumed with
    ``--resume`` skips the sections it had finished. A stored result without ``newest_key``
    (written before the section had it) is recomputed.

    Examples
    --------
    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = Path(tmp.name) / "section.json"
    >>> calls = []
    >>> def compute():
    ...     calls.append(1)
    ...     return {"gain": 2.0}
    >>> cached_section(path, False, compute), cached_section(path, True, compute), len(calls)
    ({'gain': 2.0}, {'gain': 2.0}, 1)
    >>> _ = cached_section(path, True, compute, newest_key="margin")  # older result: recomputed
    >>> len(calls)
    2
    >>> tmp.cleanup()
    """
    path = Path(path)
    if resume and path.exists():
        stored = json.loads(path.read_text())
        if newest_key is None or newest_key in stored:
            return stored
    result = compute()
    path.write_text(json.dumps(result, indent=2))
    return result


def check_resume(
    out_dir: Path, settings: dict[str, Any], resume: bool, name: str = "run.json"
) -> None:
    """Record a run's settings in ``OUT/NAME``; refuse to resume a run made with others.

    Raises
    ------
    ParameterError
        ``resume`` with a ``NAME`` whose settings differ from ``settings``.

    Examples
    --------
    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> out = Path(tmp.name)
    >>> check_resume(out, {"samples": 100}, resume=False)
    >>> json.loads((out / "run.json").read_text())
    {'samples': 100}
    >>> check_resume(out, {"samples": 100}, resume=True)  # the same settings: resumed
    >>> check_resume(out, {"samples": 200}, resume=True)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: resume: the settings differ from those of the ...
    >>> tmp.cleanup()
    """
    run_file = Path(out_dir) / name
    stored = json.loads(json.dumps(settings))
    if resume and run_file.exists() and json.loads(run_file.read_text()) != stored:
        raise ParameterError(
            "resume", f"the settings differ from those of the interrupted run in {run_file}"
        )
    run_file.write_text(json.dumps(stored, indent=2))

