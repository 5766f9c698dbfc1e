"""The sweep's workers and pools: the single-threaded worker environment, the local process pool or a
dask.distributed cluster, and the progress line (moved from ``runner.py`` in issue 28, which re-exports them).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import sys
import threading
import time

WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_WAIT_POLICY": "passive"}
_BLAS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


_GUARD = []


def _die_with_parent():
    """A worker exits when the sweep that started it dies (kill -9), so no orphan writes behind a rerun."""
    if _GUARD or multiprocessing.parent_process() is None:
        return
    _GUARD.append(True)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes
            import signal

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    ppid = os.getppid()

    def watch():
        while os.getppid() == ppid:
            time.sleep(1.0)
        os._exit(3)

    threading.Thread(target=watch, daemon=True, name="die-with-parent").start()


def worker_init():
    os.environ.update(WORKER_ENV)
    for k, v in _BLAS_ENV.items():
        os.environ.setdefault(k, v)
    _die_with_parent()


class _Progress:
    """done / total, failures, ETA from the cost model: a tqdm bar on a TTY, else a line every ``every`` s."""

    def __init__(self, total, done, stream, every=30.0):
        self.stream, self.every, self.t0, self.last = stream, every, time.time(), 0.0
        self.bar = None
        if hasattr(stream, "isatty") and stream.isatty():
            with contextlib.suppress(ImportError):
                from tqdm import tqdm

                self.bar = tqdm(total=total, initial=done, unit="run", file=stream, dynamic_ncols=True,
                                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
        self.total = total

    def update(self, done, failed, running, cost_done, cost_left, force=False):
        el = time.time() - self.t0
        eta = _fmt(el * cost_left / cost_done) if cost_done > 0 else "?"
        text = f"{failed} failed, {running} running, ETA {eta}"
        if self.bar is not None:
            self.bar.n = done + failed
            self.bar.set_postfix_str(text, refresh=True)
        elif force or time.time() - self.last >= self.every:
            self.last = time.time()
            print(f"sweep: {done}/{self.total} runs done, {text} (elapsed {_fmt(el)})", file=self.stream, flush=True)

    def note(self, text):
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _fmt(s):
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


@contextlib.contextmanager
def _env(values):
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def make_executor(workers, dask=None):
    """(executor, capacity(), close()) for the local pool or dask.distributed."""
    if dask is None:
        ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                    initializer=worker_init)
        return ex, (lambda: workers), (lambda: ex.shutdown(wait=True, cancel_futures=True))
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise RuntimeError("--dask needs dask.distributed: pip install 'granular-fw[dask]' "
                           "(or pip install 'dask[distributed]')") from None
    cluster = None
    if dask == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, env=dict(WORKER_ENV),
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(dask)
    cache = [0.0, workers]

    def capacity():  # the cluster's threads, re-read every 10 s (adaptive clusters grow)
        if time.time() - cache[0] > 10:
            cache[0], cache[1] = time.time(), max(1, sum(client.nthreads().values()))
        return cache[1]

    def close():
        client.close()
        if cluster is not None:
            cluster.close()

    return client.get_executor(pure=False), capacity, close
