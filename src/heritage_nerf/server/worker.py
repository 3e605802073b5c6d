"""Worker processes: take job ids from the huey queue and run them, one at a time.

:func:`run_worker` is ``hnerf worker``: its own loop over huey's ``dequeue`` / ``execute`` (rather
than huey's consumer) so that it owns the signals: SIGINT / SIGTERM ask the running job to stop
cleanly (training saves a checkpoint; the job goes back to the queue), a second one exits at
once. :class:`Supervisor` is how ``hnerf serve`` runs N of them beside the web process.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time

from heritage_nerf.server.channel import make_channel
from heritage_nerf.server.config import ServerConfig
from heritage_nerf.server.jobs import JobRunner
from heritage_nerf.server.queue import JobQueue
from heritage_nerf.server.storage import Store

log = logging.getLogger("heritage_nerf.server")


def run_worker(cfg: ServerConfig, device: str = "auto", parent_pid: int | None = None,
               threads: int = 0) -> int:
    """Serve jobs until a signal (or until ``parent_pid`` is gone). Returns the exit code."""
    if threads > 0:
        import torch

        torch.set_num_threads(threads)
    store = Store(cfg.data_dir, wal=cfg.queue_kind != "redis")
    channel = make_channel(cfg)
    runner = JobRunner(cfg, store, channel, device=device)
    queue = JobQueue(cfg, handler=runner.run)
    queue.check()
    runner.queue = queue
    queues = ["cuda", "main"] if device.startswith("cuda") else ["main"]
    info = {"pid": os.getpid(), "device": device, "queues": queues, "host": runner.worker_id.split(":")[0]}
    signals = {"n": 0}
    # pycolmap's glog installs its own fatal-signal handlers when it loads (SIGTERM included):
    # load it first, so that ours are the ones in place
    import heritage_nerf.capture  # noqa: F401

    def on_signal(signum, frame):
        signals["n"] += 1
        runner.shutdown.set()
        if signals["n"] > 1:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    def alive() -> None:  # the worker's own heartbeat (health's worker count), and the parent watch
        while not runner.shutdown.wait(cfg.heartbeat_seconds):
            if parent_pid is not None and os.getppid() != parent_pid:
                log.warning("hnerf serve is gone: stopping")
                runner.shutdown.set()
                return
            try:
                store.worker_seen(runner.worker_id, info)
            except Exception:  # noqa: BLE001
                log.exception("worker heartbeat failed")

    store.worker_seen(runner.worker_id, info)
    threading.Thread(target=alive, daemon=True).start()
    log.info("worker %s on %s queue, device %s", runner.worker_id, cfg.queue_kind, device)
    try:
        while not runner.shutdown.is_set():
            try:
                if not queue.work_one(queues) and cfg.queue_kind != "redis":
                    time.sleep(0.25)  # the SQLite queue does not block; Redis reads block 0.5 s
            except Exception:  # noqa: BLE001  (the queue unreachable -- Redis restarting: wait, try again)
                log.exception("the queue cannot be read: trying again in 1 s")
                runner.shutdown.wait(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        try:
            store.worker_gone(runner.worker_id)
        except Exception:  # noqa: BLE001
            pass
        channel.close()
    return 0


def worker_command(cfg: ServerConfig, device: str = "auto", threads: int = 0) -> list[str]:
    cmd = [sys.executable, "-m", "heritage_nerf.cli.main", "worker", "--data-dir", str(cfg.data_dir),
           "--device", device, "--parent-pid", str(os.getpid()),
           "--heartbeat", str(cfg.heartbeat_seconds), "--lease", str(cfg.lease_seconds),
           "--checkpoint-minutes", str(cfg.checkpoint_minutes)]
    if cfg.queue:
        cmd += ["--queue", cfg.queue]
    if threads:
        cmd += ["--threads", str(threads)]
    return cmd


class Supervisor:
    """Keeps ``hnerf serve``'s workers running: one that dies (killed, out of memory) is started
    again; its job is re-queued by the lease reaper and resumed by a worker."""

    def __init__(self, cfg: ServerConfig, n: int, device: str = "auto", threads: int = 0):
        self.cmd = worker_command(cfg, device, threads)
        self.procs = [self._start() for _ in range(n)]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="hnerf-supervisor")
        self._thread.start()

    def _start(self) -> subprocess.Popen:
        # their own session: a Ctrl-C in the terminal reaches only hnerf serve, which then stops each
        # worker with exactly one signal (a second one would mean "exit now")
        return subprocess.Popen(self.cmd, start_new_session=True)

    def _watch(self) -> None:
        started = [time.monotonic()] * len(self.procs)
        while not self._stop.wait(1.0):
            for i, p in enumerate(self.procs):
                # at most one restart per slot every 10 s: a worker that cannot start is not spun
                if p.poll() is not None and not self._stop.is_set() and time.monotonic() - started[i] > 10:
                    log.warning("worker %d exited with %s: starting another", p.pid, p.returncode)
                    self.procs[i] = self._start()
                    started[i] = time.monotonic()

    def stop(self, grace: float = 20.0) -> None:
        self._stop.set()
        self._thread.join()
        stop_workers(self.procs, grace)


def stop_workers(procs: list[subprocess.Popen], grace: float = 20.0) -> None:
    """Ask each worker to stop (its job checkpoints and goes back to the queue), then kill the
    ones still running after ``grace`` seconds (their leases expire and the jobs are re-queued)."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
