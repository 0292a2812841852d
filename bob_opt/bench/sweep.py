"""Sweeps of independent, seeded cases, stored as they finish, on one machine or on Ray.

A bench hands :func:`run_cases` its cases (each with a unique ``key``) and a function
that turns one case into a JSON-ready record. Each record is written, as soon as its
case finishes, as one line of a JSON Lines store (sorted keys); a sweep started again
with the same store computes only the cases whose records are missing, errors, or made
by other code (each record carries :func:`code_version`), so an interrupted sweep
(Ctrl-C, a lost driver, a lost machine) resumes where it stopped. An
exception in a case becomes that case's error record; a worker process
that dies mid-case is retried (Ray: ``max_retries``; the local pool: see
:func:`_on_pool`), and a case that keeps killing its worker is recorded with that error,
not lost.

Where the cases run:

* serially (``jobs=1``), or on a local process pool (``jobs=N``);
* on Ray (``ray="auto"`` for a running cluster or a local one, or a cluster's address):
  each case is one Ray task. Ray is the optional extra ``pip install -e '.[cluster]'``.

The merge is the bench's own code over the records, which come back in the order of
the cases whatever finished first, so every way of running gives identical results.
"""

from __future__ import annotations

import hashlib
import json
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, is_dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Sequence

from bob_opt.errors import InputError

Record = dict[str, Any]
#: Tries of a case whose worker dies before it is recorded as failed.
TRIES = 3
_PACKAGE = Path(__file__).resolve().parents[1]


@lru_cache(maxsize=1)
def code_version() -> str:
    """A digest of the program a case runs: the package's sources and data, and the
    shipped task files beside it. A stored record made by other code is not reused."""
    digest = hashlib.sha256()
    files = sorted(p for pattern in ("**/*.py", "**/*.toml") for p in _PACKAGE.glob(pattern))
    files += sorted((_PACKAGE.parent / "tasks").glob("*.toml"))
    for path in files:
        digest.update(str(path.relative_to(_PACKAGE.parent)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


def load(path: Path) -> dict[str, Record]:
    """The records stored in ``path`` by key (a torn last line, from a killed sweep, is
    dropped; a later record of a key wins)."""
    done: dict[str, Record] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "key" in rec:
                done[rec["key"]] = rec
    return done


def _drop_torn_tail(path: Path) -> None:
    """Cut a last line that has no end (a sweep killed while writing it), so that the
    next record starts a line of its own."""
    if not path.exists():
        return
    with path.open("rb+") as f:
        data = f.read()
        if data and not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)


class _Progress:
    """One line per finished case: done, failed and left, with an ETA."""

    def __init__(self, total: int, echo: Callable[[str], None]) -> None:
        self.total, self.echo = total, echo
        self.done = self.failed = 0
        self.t0 = time.perf_counter()

    def __call__(self, rec: Record) -> None:
        self.done += 1
        self.failed += rec.get("status") == "error"
        left = self.total - self.done
        eta = (time.perf_counter() - self.t0) / self.done * left
        note = f" ({rec['fault_kind']})" if rec.get("fault_kind") else ""
        self.echo(f"  [{self.done}/{self.total}] {rec['key']}: {rec.get('status', 'done')}{note}"
                  f"; {self.failed} failed, {left} left" + (f", about {eta:.0f} s" if left else ""))


def _error(case: Any, why: str) -> Record:
    """A case's error record: its key, its fields (a dataclass case's), the error."""
    fields = asdict(case) if is_dataclass(case) and not isinstance(case, type) else {}
    return {"key": case.key, **fields, "status": "error", "error": why}


class _Guarded:
    """``run_case`` with its exceptions as the case's error record (picklable, for the
    local pool and for Ray)."""

    def __init__(self, run_case: Callable[[Any], Record]) -> None:
        self.run_case = run_case

    def __call__(self, case: Any) -> Record:
        try:
            return self.run_case(case)
        except Exception as exc:  # noqa: BLE001 - the case's record says what went wrong
            return _error(case, f"{type(exc).__name__}: {exc}")


def run_cases(cases: Sequence[Any], run_case: Callable[[Any], Record], store: Path,
              jobs: int = 1, ray: str | None = None,
              echo: Callable[[str], None] = print) -> list[Record]:
    """Every case's record, in the order of ``cases``: from ``store`` where it is there,
    else computed (serially, on ``jobs`` local processes or on Ray at ``ray``) and
    appended to ``store`` as it finishes."""
    store.parent.mkdir(parents=True, exist_ok=True)
    keys = [c.key for c in cases]
    if len(set(keys)) != len(keys):
        raise ValueError("the cases' keys are not unique")
    version = code_version()
    done = load(store)
    _drop_torn_tail(store)
    # a case recorded as an error or as interrupted (a store from before interruptions
    # stopped the sweep), or by other code, is run again (its record is replaced)
    missing = [c for c in cases if c.key not in done
               or done[c.key].get("status") in ("error", "interrupted")
               or done[c.key].get("version") != version]
    where = f"Ray ({ray})" if ray else f"{jobs} processes" if jobs > 1 else "this process"
    echo(f"{len(cases)} cases: {len(cases) - len(missing)} stored in {store}, "
         f"{len(missing)} to run on {where}")
    progress = _Progress(len(missing), echo)
    run_case = _Guarded(run_case)
    with store.open("a") as out:
        def keep(rec: Record) -> None:
            if rec.get("status") == "interrupted":
                # a Ctrl-C or a kill stopped the case's run: that is the sweep's stop, not
                # the case's outcome (stored, it would count as one, and never be rerun)
                echo(f"  {rec['key']}: interrupted, not stored; the sweep stops (the same "
                     f"command again runs what is missing)")
                raise KeyboardInterrupt(f"{rec['key']} was interrupted")
            line = json.dumps({**rec, "version": version}, sort_keys=True, default=_plain)
            rec = json.loads(line)  # as the store will give it back
            out.write(line + "\n")
            out.flush()
            done[rec["key"]] = rec
            progress(rec)

        if ray and missing:
            _on_ray(missing, run_case, ray, keep)
        elif jobs > 1 and missing:  # even one case: one that kills its process must not kill ours
            _on_pool(missing, run_case, jobs, keep)
        else:
            for case in missing:
                keep(run_case(case))
    return [done[k] for k in keys]


#: Record fields, at any depth, that measure the machine, not the case: left out of
#: :func:`write_results`.
MACHINE_FIELDS = frozenset({"wall_s", "compute_ms"})


def _case_only(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _case_only(v) for k, v in value.items() if k not in MACHINE_FIELDS}
    if isinstance(value, list):
        return [_case_only(v) for v in value]
    return value


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as JSON numbers and lists."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


def write_results(records: Sequence[Record], path: Path) -> None:
    """The sweep's result file: one line per case, sorted by key, without the fields
    that measure the machine (:data:`MACHINE_FIELDS`): byte-identical for the same cases
    however they were run."""
    lines = [json.dumps(_case_only(r), sort_keys=True)
             for r in sorted(records, key=lambda r: r["key"])]
    path.write_text("".join(line + "\n" for line in lines))


def _died(case: Any, why: str) -> Record:
    return _error(case, f"its worker died {TRIES} times: {why}")


def _on_pool(cases: Sequence[Any], run_case: Callable[[Any], Record], jobs: int,
             keep: Callable[[Record], None]) -> None:
    """On ``jobs`` local processes. A worker's death breaks the whole pool, so which case
    killed it is not known: the cases left are run again in a fresh pool, and after a
    second breakage each alone, where a case that kills its worker :data:`TRIES` times
    is recorded as failed."""
    import multiprocessing as mp

    def in_pool(todo: Sequence[Any], workers: int) -> list[Any]:
        """The cases of ``todo`` whose pool broke before they finished."""
        broken = []
        pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("fork"))
        try:
            futures = [(pool.submit(run_case, c), c) for c in todo]
            for future, case in futures:
                try:
                    keep(future.result())
                except BrokenProcessPool:
                    broken.append(case)
        except BaseException:  # a Ctrl-C, a kill, an interrupted case: no case is started
            pool.shutdown(wait=False, cancel_futures=True)  # after those running now
            raise
        pool.shutdown()
        return broken

    left = in_pool(in_pool(cases, jobs), jobs)
    for case in left:
        for _ in range(TRIES):
            if not in_pool([case], 1):
                break
        else:
            keep(_died(case, "its process ended before the case did"))


def _call(run_case: Callable[[Any], Record], case: Any) -> Record:
    """``run_case(case)``: the function each Ray task runs."""
    return run_case(case)


def _on_ray(cases: Sequence[Any], run_case: Callable[[Any], Record], address: str,
            keep: Callable[[Record], None]) -> None:
    try:
        import ray
    except ImportError:
        raise InputError("--ray", "Ray is not installed: pip install -e '.[cluster]'") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=None if address == "auto" else address, include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    try:
        _submit(ray, cases, run_case, keep)
    finally:
        if started:  # ours to end: `bob` leaves by os._exit, past Ray's own atexit hook
            ray.shutdown()


def _submit(ray, cases: Sequence[Any], run_case: Callable[[Any], Record],
            keep: Callable[[Record], None]) -> None:
    remote = ray.remote(max_retries=TRIES - 1, retry_exceptions=False)(_call)
    # a bounded window of tasks in flight: the driver's memory stays small however many
    # cases, and an interrupted driver leaves few cases half done
    window = max(4, 4 * int(ray.cluster_resources().get("CPU", 1)))
    queue = list(reversed(cases))
    pending: dict[Any, Any] = {}
    while queue or pending:
        while queue and len(pending) < window:
            case = queue.pop()
            pending[remote.remote(run_case, case)] = case
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            case = pending.pop(ref)
            try:
                keep(ray.get(ref))
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                    ray.exceptions.RayTaskError) as exc:  # its worker lost TRIES times
                keep(_died(case, type(exc).__name__))


def add_options(parser, out: str) -> None:
    """A sweep bench's ``--out`` (its folder, default ``out``: where cases.jsonl keeps each
    finished case), ``--jobs`` and ``--ray`` options."""
    from pathlib import Path

    parser.add_argument("--out", type=Path, default=Path(out),
                        help=f"output folder (default {out}); its cases.jsonl keeps every "
                        "finished case, and a rerun computes only the missing ones")
    parser.add_argument("--jobs", type=int, default=1, help="parallel local processes")
    parser.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS",
                        help="run each case as a Ray task: on the cluster at ADDRESS, or "
                        "'auto' (the default with --ray: a running cluster, else a local one), "
                        "or 'local' (a new local one); needs pip install -e '.[cluster]'")

