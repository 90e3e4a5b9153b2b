"""Where a study's crossings run: this process (`SerialExecutor`), a local process pool
(`PoolExecutor`, workers that ignore Ctrl-C and die with their parent) or a Dask cluster
(`DaskExecutor`, `check_scheduler`).  Each has ``submit``, ``as_completed``, ``cancel`` and
``close``; `master.study.execute` runs the study's tasks on one of them."""
from __future__ import annotations

import time
from concurrent.futures import Future


class SerialExecutor:
    """Runs the tasks in this process, one at a time as `as_completed` reaches them, so each is
    stored before the next begins (``--workers 0``: debugging, profiling).  Ctrl-C is not a task's
    failure: its KeyboardInterrupt (`CrossingInterrupted` from inside an engine's loop) ends the
    study, which then stores nothing of that task."""

    def submit(self, fn, *a, priority=0, key=None):
        f = Future()
        f.task = (fn, a)
        return f

    def as_completed(self, futures):
        for f in list(futures):
            if not f.done():
                fn, a = f.task
                try:
                    f.set_result(fn(*a))
                except Exception as exc:  # noqa: BLE001 - recorded like a worker's failure (KeyboardInterrupt is not one)
                    f.set_exception(exc)
            yield f

    def cancel(self, futures):
        pass

    def close(self):
        pass


class PoolExecutor:
    """A process pool over the local cores; workers are forked where that is safe (`side.fork_safe`:
    Linux, this process on one thread, no FMU loaded here: they start with this process's modules
    imported), spawned elsewhere.  Given `window` tasks at a time (`execute.run_points`), so that a
    study's figure, submitted when its points are done, runs before the crossings left.  After an
    interruption (`cancel`) `close` terminates the workers instead of waiting for their running
    crossings."""

    shares_files = True  # its workers write to this machine's files (the study's plots: `study.job`)

    def __init__(self, workers):
        from master.process import side as side_process

        # each worker (`side.worker_init`): one BLAS thread for the whole process (the products are
        # small; several workers' threads would fight over the cores), Ctrl-C ignored from its first
        # instruction (the parent stops the workers, none prints a traceback), ended with its parent (no
        # orphans after a SIGKILL of the study); the joint's modal bases shared through the basis cache on
        # disk ($MBEJ_BASIS_CACHE inherited), the temporary folders under the parent's ($MBEJ_TMP_ROOT)
        self.pool = side_process.pool(workers, fork=True)
        self.window = 2 * workers  # tasks in flight: one running and one queued per worker
        self._abort = False

    def submit(self, fn, *a, priority=0, key=None):
        return self.pool.submit(fn, *a)

    def as_completed(self, futures):
        from concurrent.futures import as_completed
        return as_completed(futures)

    def cancel(self, futures):
        self._abort = True
        for f in futures:
            f.cancel()

    def close(self):
        """Wait for the workers; after an interruption (`cancel`) terminate them instead (nothing of
        their running crossings is stored)."""
        from master.process import side as side_process

        if not self._abort:
            self.pool.shutdown(wait=True, cancel_futures=True)
            return
        side_process.stop(self.pool, terminate=True)


CONNECT_TIMEOUT_S = 5.0  # how long to wait for a Dask scheduler to answer [s] (distributed's default: 30)


def check_scheduler(address, timeout=CONNECT_TIMEOUT_S):
    """ScenarioError (exit 2) unless something at ``address`` (``tcp://host:port`` or
    ``host:port``) accepts a TCP connection and speaks first within ``timeout`` seconds, as a Dask
    scheduler does (its handshake, at once): a refused, unroutable or silent address fails in at
    most that long, before any work (distributed's own connect waited 30 s, and for a port that
    accepts but never answers, until the peer went away)."""
    import socket
    from urllib.parse import urlsplit

    from master.inputs.scenario import ScenarioError

    text = address if "://" in address else f"tcp://{address}"
    parts = urlsplit(text)
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if parts.scheme not in ("tcp", "tls") or not host or port is None:
        raise ScenarioError(f"--scheduler {address!r}: give the scheduler's address as tcp://host:port")
    t0 = time.monotonic()
    try:
        conn = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        reason = "no answer" if isinstance(exc, socket.timeout) else (exc.strerror or str(exc))
        raise ScenarioError(f"--scheduler {address!r}: cannot connect to {host}:{port} within {timeout:g} s: "
                            f"{reason}") from None
    try:
        conn.settimeout(max(0.1, timeout - (time.monotonic() - t0)))
        first = conn.recv(1)
    except OSError:
        first = b""
    finally:
        conn.close()
    if not first:
        raise ScenarioError(f"--scheduler {address!r}: {host}:{port} accepts connections but no Dask scheduler "
                            f"answered within {timeout:g} s")


class DaskExecutor:
    """A Dask distributed cluster; workers need the package installed."""

    def __init__(self, address):
        from distributed import Client

        from master.inputs.scenario import ScenarioError

        check_scheduler(address)
        try:  # something answers the TCP connection; is it a Dask scheduler?
            self.client = Client(address, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, MemoryError, ValueError, TypeError) as exc:  # garbage can ask for EiB
            raise ScenarioError(f"--scheduler {address!r}: no Dask scheduler answered within {CONNECT_TIMEOUT_S:g} s "
                                f"({type(exc).__name__}: {str(exc)[:200]})") from None

    def scatter(self, obj):
        return self.client.scatter(obj, broadcast=True)

    def submit(self, fn, *a, priority=0, key=None):
        return self.client.submit(fn, *a, priority=priority, key=key, pure=False)

    def as_completed(self, futures):
        from distributed import as_completed
        return as_completed(futures)

    def cancel(self, futures):
        self.client.cancel(list(futures))

    def close(self):
        self.client.close()
