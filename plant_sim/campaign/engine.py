"""Running a campaign's runs as Dask tasks, resumably.

Without a scheduler address a ``distributed.LocalCluster`` is started on
127.0.0.1 (one single-threaded worker process per core, its dashboard on
127.0.0.1 at a free port: the link is printed); with one (``tcp://HOST:8786``)
the same tasks go to that cluster, whose workers need this package installed.
Before any task every worker reports the code it imports and its packages
(``provenance``): one that differs from the client refuses the campaign,
naming that worker. A worker plugin warms every worker up once (numba's cached
plant code, the controller's imports) and the process then serves run after
run. Task keys carry an id of this client's run: two clients on one scheduler
share no task.

Output folder::

    campaign.json     the campaign's fingerprint and the code's: a folder holds
                      the rows of one campaign computed by one code version
    shards/*.parquet  rows as they complete (every SHARD_ROWS rows or SHARD_SECONDS)
    runs.parquet      every row, by index, once all runs are done

Every file carries ``execute.schema_metadata`` (units, provenance). A rerun of
the same campaign into the same folder reads what is there and submits only
the runs that are missing or "errored": an interrupted campaign (Ctrl-C,
SIGTERM, a lost machine) loses at most the rows not yet in a shard (none on
Ctrl-C or SIGTERM: the buffer is flushed first). Where a sample's draw does not
depend on the sample count (``Campaign.grows``), ``samples`` is not part of the
fingerprint: runs are numbered sample by sample, so a campaign grown to more
samples keeps its rows and runs only the new ones.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
import threading
import time
import uuid
from pathlib import Path

from ..errors import CampaignError
from .execute import ERRORED, error_row, run_one
from .provenance import check_workers, code_version
from .spec import Campaign

SHARD_ROWS = 50
SHARD_SECONDS = 20.0
RUNS_FILE = "runs.parquet"


def warm_up() -> None:
    """Load everything a run needs into this process (numba's cached plant code,
    the controller and its estimator's imports) with a short closed loop. (The
    fishhook's delta_ini is computed by a worker's first fishhook, then cached.)"""
    from palsctl.config import Config

    from ..scenarios.manoeuvres import StepSteer
    from ..sim import simulate
    from ..controllers import make_controller
    from ..vehicle.params import load_vehicle

    simulate(load_vehicle("pals"), StepSteer(t_start=0.05, hold=0.05),
             controller=make_controller("FF_PID", Config()))


def _plugin():
    from distributed import WorkerPlugin

    class WarmUp(WorkerPlugin):
        """Runs ``warm_up`` once per worker, off the worker's event loop."""

        name = "plant-sim-warm-up"

        async def setup(self, worker):
            await asyncio.get_running_loop().run_in_executor(None, warm_up)

    return WarmUp()


def open_client(scheduler: str | None = None, workers: int | None = None):
    """A Dask client on ``scheduler``, or on a new loopback LocalCluster of
    ``workers`` processes (default: one per core) with its dashboard on
    127.0.0.1. Every worker is checked to run this process's code and packages
    (``provenance.check_workers``: CampaignError naming the first that does
    not), then warmed up."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot reach it ({exc})") from None
    else:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               scheduler_port=0, dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        check_workers(client)
        client.register_plugin(_plugin())
    except BaseException:
        close_client(client)
        raise
    return client


def close_client(client) -> None:
    cluster = client.cluster
    client.close()
    if cluster is not None:
        cluster.close()


# ------------------------------------------------------------------------------------
# output folder
# ------------------------------------------------------------------------------------

class Store:
    """The output folder: which runs are done, and rows written atomically.
    ``fresh`` drops the rows already there. Rows of another campaign are
    refused; rows of another code version too, unless the campaign was
    complete (then rerunning it means wanting it anew: they are dropped).
    An "errored" row stands in for its run until the run is done: a rerun
    submits it again. ``metadata``: the Parquet schema metadata of every file
    written ({str: str}, e.g. ``execute.schema_metadata``)."""

    def __init__(self, out: Path, campaign: Campaign, fresh: bool = False, metadata: dict | None = None):
        self.out = Path(out)
        self.runs = campaign.runs
        self.metadata = metadata or {}
        self.shards = self.out / "shards"
        self.shards.mkdir(parents=True, exist_ok=True)
        stamp = self.out / "campaign.json"
        mine = {"name": campaign.name, "fingerprint": campaign.fingerprint, "runs": campaign.runs,
                "code": code_version()}
        theirs = json.loads(stamp.read_text()) if stamp.exists() else {}
        if self._files() and not fresh:
            if theirs.get("fingerprint") != campaign.fingerprint:
                raise CampaignError(f"--out {self.out}: holds results of another campaign "
                                    f"({theirs.get('name')!r}, fingerprint {str(theirs.get('fingerprint'))[:12]}); "
                                    f"choose another folder, or --fresh to replace them")
            if theirs.get("code") != mine["code"]:
                if len(self.done()) < campaign.runs:
                    raise CampaignError(f"--out {self.out}: its rows come from another version of "
                                        f"plant_sim/palsctl (code {str(theirs.get('code'))[:12]}, now "
                                        f"{mine['code'][:12]}); --fresh to rerun them all")
                fresh = True        # a finished campaign of older code, run again: anew
        if fresh:
            for f in self._files():
                f.unlink()
        stamp.write_text(json.dumps(mine, indent=2) + "\n")

    def _files(self) -> list[Path]:
        runs = self.out / RUNS_FILE
        return ([runs] if runs.exists() else []) + sorted(self.shards.glob("*.parquet"))

    def table(self):
        """Every stored row, by index, each index once (a run's row before an
        "errored" one of it; a pyarrow Table, or None)."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        files = self._files()
        if not files:
            return None
        table = pa.concat_tables([pq.read_table(f).replace_schema_metadata(None) for f in files],
                                 promote_options="default")
        table = table.filter(pc.less(table.column("index"), self.runs))
        table = table.append_column("_errored", pc.equal(table.column("outcome"), ERRORED))
        table = table.take(pc.sort_indices(table, [("index", "ascending"), ("_errored", "ascending")]))
        table = table.drop_columns(["_errored"])
        idx = table.column("index").to_numpy()
        keep = [0] + [k for k in range(1, len(idx)) if idx[k] != idx[k - 1]] if len(idx) else []
        return table.take(keep).replace_schema_metadata(self.metadata)

    def done(self) -> set[int]:
        """Indices with a row that is not "errored"."""
        import pyarrow.parquet as pq

        out: set[int] = set()
        for f in self._files():
            t = pq.read_table(f, columns=["index", "outcome"]).to_pydict()
            out.update(i for i, o in zip(t["index"], t["outcome"]) if o != ERRORED)
        return {i for i in out if i < self.runs}

    def write_shard(self, rows: list[dict]) -> None:
        import pyarrow as pa

        if not rows:
            return
        self._write(pa.Table.from_pylist(rows), self.shards / f"shard-{time.time_ns()}-{os.getpid()}.parquet")

    def _write(self, table, path: Path) -> None:
        import pyarrow.parquet as pq

        tmp = path.with_suffix(".tmp")
        pq.write_table(table.replace_schema_metadata(self.metadata), tmp)
        os.replace(tmp, path)

    def consolidate(self):
        """Merge the shards into runs.parquet (atomically); the merged table."""
        table = self.table()
        if table is None:
            return None
        self._write(table, self.out / RUNS_FILE)
        for f in self.shards.glob("*.parquet"):
            f.unlink()
        return table


# ------------------------------------------------------------------------------------
# running
# ------------------------------------------------------------------------------------

class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (what a batch scheduler sends before killing a job): like
    Ctrl-C, the rows received are saved first and a rerun resumes."""


def _raise_terminated(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)       # a second TERM must not interrupt the flush
    raise Terminated("SIGTERM")


def _duration(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Rate:
    """Runs/s and the time left, from the first finished run on (cluster
    start-up and warm-up excluded): (received - 1) runs over the time since
    the first arrived."""

    def __init__(self, todo: int):
        self.todo, self.received, self.t_first, self.t_last = todo, 0, None, None

    def add(self) -> None:
        self.received += 1
        self.t_last = time.perf_counter()
        if self.t_first is None:
            self.t_first = self.t_last

    @property
    def runs_per_s(self) -> float | None:
        if self.received < 2:
            return None
        return (self.received - 1) / max(self.t_last - self.t_first, 1e-9)

    def text(self) -> str:
        r = self.runs_per_s
        if r is None:
            return "first run pending" if not self.received else "rate after the second run"
        return f"{r:.2f} runs/s, ETA {_duration((self.todo - self.received) / r)}"


def run_campaign(campaign: Campaign, out: Path, client=None, scheduler: str | None = None,
                 workers: int | None = None, progress: bool = True, on_row=None, fresh: bool = False,
                 keep_going: bool = False, retries: int = 0, say=None) -> dict:
    """Run every run of ``campaign`` not yet stored in ``out``; returns
    ``{"submitted", "done", "errored", "wall_s", "runs_per_s", "table"}``
    (``runs_per_s`` from the first finished run on, None below two runs).
    ``client`` (a Dask client) is used as is; otherwise one is opened
    (``open_client``) and closed. Either way every worker is checked first to
    run this process's code and packages. ``on_row`` is called with each row
    as it arrives; ``say`` with lines for the user (the dashboard link).

    A failed run is retried up to ``retries`` times (on any worker); then,
    with ``keep_going``, it is kept as an "errored" row (the error in its
    ``error`` column; a rerun tries it again) and the campaign goes on, else
    the campaign stops with CampaignError. A worker running other code always
    stops it. An exception, KeyboardInterrupt or SIGTERM (``Terminated``) first
    saves the rows received. ``fresh``: drop the rows stored in ``out``."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .execute import schema_metadata

    code = code_version()
    store = Store(out, campaign, fresh, metadata=schema_metadata(campaign, code))
    done = store.done()
    todo = [i for i in range(campaign.runs) if i not in done]
    t0 = time.perf_counter()
    rate = Rate(len(todo))
    errored = 0
    if todo:
        own = client is None
        main_thread = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGTERM, _raise_terminated) if main_thread else None
        buffer: list[dict] = []
        futures = []
        try:
            client = client or open_client(scheduler, workers)
            check_workers(client)
            if say is not None:
                say(f"Dask dashboard: {client.dashboard_link}")
            from distributed import as_completed

            last_flush = time.monotonic()
            shared = client.scatter(campaign, broadcast=True)
            run_id = uuid.uuid4().hex[:12]            # two clients on one scheduler never share a task
            futures = client.map(run_one, [shared] * len(todo), todo, code=code, pure=False, retries=retries,
                                 key=[f"campaign-{campaign.fingerprint[:12]}-{run_id}-{i}" for i in todo])
            index_of = {f.key: i for f, i in zip(futures, todo)}
            columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                       TextColumn("{task.fields[rate]}"), TimeElapsedColumn())
            with Progress(*columns, disable=not progress) as bar:
                task = bar.add_task(campaign.name, total=campaign.runs, completed=len(done), rate=rate.text())
                for fut in as_completed(futures):
                    index = index_of[fut.key]
                    try:
                        row = fut.result()
                    except CampaignError:
                        raise                         # a worker of other code: no row of it is wanted
                    except Exception as exc:
                        if not keep_going:
                            raise CampaignError(f"run {index} failed: {type(exc).__name__}: {exc} "
                                                f"(reproduce it with --run {index}; --keep-going records "
                                                f"it as errored and goes on)") from exc
                        row = error_row(campaign, index, exc)
                        errored += 1
                    fut.release()
                    buffer.append(row)
                    if on_row is not None:
                        on_row(row)
                    if len(buffer) >= SHARD_ROWS or time.monotonic() - last_flush > SHARD_SECONDS:
                        store.write_shard(buffer)
                        buffer, last_flush = [], time.monotonic()
                    rate.add()
                    bar.update(task, advance=1, rate=rate.text())
        finally:
            store.write_shard(buffer)
            if futures:
                client.cancel(futures)
            if own and client is not None:
                close_client(client)
            if main_thread:
                signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
    table = store.consolidate()
    return {"submitted": len(todo), "done": len(done), "errored": errored, "wall_s": time.perf_counter() - t0,
            "runs_per_s": rate.runs_per_s, "table": table}
