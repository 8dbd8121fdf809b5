"""Run a grid: every run of a spec once, on a local process pool (default) or on Ray.

Grid folder::

    grid.json              the spec and its hash (another grid's folder is refused)
    runs/<run id>/         one run folder each (extlearn.rl.records); result.json = finished
    runs/<run id>/error.txt  a run that failed, with its error (retried on the next start)
    runs.zip               packed runs, <run id>.json each (a pack copied back, runs --reuse copied):
                           finished

A killed grid resumes where it was: finished runs are skipped, unfinished ones resume from
their own checkpoints. A failing run is recorded and does not stop the others. Progress is a bar
on a terminal and, elsewhere (a log file), one line on stderr per run that ends.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import multiprocessing as mp
import os
import shutil
import signal
import socket
import sys
import threading
import time
import traceback
from dataclasses import asdict, replace
from pathlib import Path

from tqdm import tqdm

from extlearn.common.archive import member_names, read_member, write_archive
from extlearn.common.errors import ExtlearnError, first_line
from extlearn.common.fileio import MAX_RECORDS_BYTES, atomic_write_text, check_output, claim_folder, exclusive
from extlearn.experiments.spec import GridSpec, run_id
from extlearn.experiments.stats import read_grid_record, run_folders
from extlearn.rl.records import PACK_ARCHIVE, args_from_dict, is_finished, packed_run, read_result

BACKENDS = ("local", "ray")


def run_one(args: dict) -> dict:
    """Train one run (in a worker); never raises: failures come back as {"error": ...}."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)
    from extlearn.rl.train import train

    out = Path(args["out"])
    try:
        result = train(args_from_dict(args), progress=False)
        (out / "error.txt").unlink(missing_ok=True)
        return {"out": str(out), "steps": result["steps"]}
    except Exception as e:  # recorded, the grid goes on
        out.mkdir(parents=True, exist_ok=True)
        msg = str(e) if isinstance(e, ExtlearnError) else traceback.format_exc()
        (out / "error.txt").write_text(msg)
        return {"out": str(out), "error": msg.strip().splitlines()[-1]}


def prepare_grid(spec: GridSpec, grid_dir: str | Path) -> list[dict]:
    """Create or check the grid folder; the runs still to do, as argument dicts."""
    grid_dir = Path(grid_dir)
    meta = grid_dir / "grid.json"
    digest = spec.digest()
    if meta.is_file():
        old = read_grid_record(meta)
        if old["digest"] != digest:
            raise ExtlearnError(f"{grid_dir}: results of another grid ({old['spec']['name']!r}, hash "
                                f"{old['digest']}); this spec's hash is {digest}: use another folder")
    else:
        claim_folder(grid_dir, "a grid")
        grid_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(meta, json.dumps({"digest": digest, "spec": spec.as_dict()}, indent=2))
    todo = []
    for args in spec.runs():
        out = grid_dir / "runs" / run_id(args)
        if not is_finished(out):
            todo.append(asdict(replace(args, out=str(out))))
    return todo


def _progress(total: int, already: int):
    # disable=None: a terminal only
    return tqdm(total=total, initial=already, unit="run", desc="grid", dynamic_ncols=True, disable=None)


def run_grid(spec: GridSpec, grid_dir: str | Path, backend: str = "local", workers: int | None = None,
             address: str | None = None, progress: bool = True, reuse: tuple = ()) -> dict:
    """Run what is left of the grid; returns counts {"total", "done", "failed", "ran", "reused"}.
    ``reuse``: other grid folders (or packs) whose finished runs this grid shares (the same run
    id: the same identity) are copied in instead of trained again, e.g. a recipe that changes
    only Ext-LEARN's potential keeps the other kinds' runs."""
    if backend not in BACKENDS:
        raise ExtlearnError(f"{backend!r}: expected one of {', '.join(BACKENDS)}", setting="backend")
    if backend == "local" and address:
        raise ExtlearnError("is for the ray backend", setting="address")
    if backend == "ray" and address and address != "auto":
        _check_reachable(address)  # before anything is written or started

    spec.check_inputs()  # before anything is written
    grid_dir = check_output(grid_dir, "out", folder=True)
    reuse = [Path(r) for r in reuse]
    for other in reuse:
        if not (other / "grid.json").is_file():
            raise ExtlearnError(f"{other}: not a grid folder or pack (no grid.json)", setting="reuse")
        if grid_dir.exists() and other.resolve() == grid_dir.resolve():
            raise ExtlearnError(f"{other}: is this grid's own folder", setting="reuse")
    if grid_dir.is_dir() and not (grid_dir / "grid.json").is_file() and any(grid_dir.iterdir()):
        prepare_grid(spec, grid_dir)  # the one-line refusal, before a lock file is left in someone's folder
    found = _reusable(spec, grid_dir, reuse)  # read and checked before the grid's folder is written
    with exclusive(grid_dir / ".lock", str(grid_dir)):
        return _run_grid(spec, grid_dir, backend, workers, address, progress, found)


def _reusable(spec: GridSpec, grid_dir: Path, others: list[Path]) -> dict[str, tuple[Path, bytes | None]]:
    """The runs of ``spec`` that ``grid_dir`` has not finished and a grid or pack in ``others`` has,
    by run id: where each is, and a packed one's record as this grid's archive will keep it. Each is
    read and checked in full (result, config, episode records: ``packed_run``) before anything of
    this grid is written, so a damaged source or a bzip2 bomb in a pack is one line and no grid
    folder is left behind."""
    if not others:
        return {}
    held = [run_folders(o) for o in others]
    found = {}
    for args in spec.runs():
        rid = run_id(args)
        src = next((h[rid] for h in held if rid in h), None)
        if src is None or is_finished(grid_dir / "runs" / rid):
            continue
        if read_result(src / "result.json")["identity"] != args.identity():
            raise ExtlearnError(f"{src}: its result's identity is not this run's (a damaged or edited record)",
                                setting="reuse")
        data = packed_run(src)  # every record of it checked, not only the result
        found[rid] = (src, None if (src / "result.json").is_file() else data)
    return found


def _copy_finished(todo: list[dict], found: dict[str, tuple[Path, bytes | None]]) -> list[dict]:
    """The runs of ``todo`` that are not in ``found`` (``_reusable``: read and checked already);
    those that are are copied in (a packed run into this grid's archive, all at once; a run
    folder's configs and episode records, result last: a copy cut short is an unfinished run)."""
    left, packed, replaced = [], {}, []
    for args in todo:
        out = Path(args["out"])
        if out.name not in found:
            left.append(args)
            continue
        src, data = found[out.name]
        if data is not None:  # a packed run: a member of this grid's archive
            packed[f"{out.name}.json"] = data
            replaced.append(out)
            continue
        if out.exists():
            shutil.rmtree(out)  # an unfinished attempt of this grid's own
        tmp = out.with_name(out.name + ".copy")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for name in ("config.json", "episodes.jsonl", "episodes.jsonl.gz"):
            if (src / name).is_file():
                shutil.copyfile(src / name, tmp / name)
        shutil.copyfile(src / "result.json", tmp / "result.json")
        tmp.rename(out)
    if packed:
        archive = Path(todo[0]["out"]).parents[1] / PACK_ARCHIVE
        held = {m: read_member(archive, m, MAX_RECORDS_BYTES, "a pack's runs")
                for m in member_names(archive, "a pack's runs")}
        write_archive(archive, {**held, **packed})
        for out in replaced:  # an unfinished attempt of this grid's own, once the archive holds the run
            shutil.rmtree(out, ignore_errors=True)
    return left


def _run_grid(spec, grid_dir, backend, workers, address, progress, found=None) -> dict:
    todo = prepare_grid(spec, grid_dir)
    waiting = len(todo)
    if found:
        todo = _copy_finished(todo, found)
    total = len(spec.runs())
    bar = _progress(total, total - len(todo)) if progress else None
    failed = []
    state = {"running": 0}
    start, ended, trained = time.monotonic(), 0, 0
    pool_size = None if address else min(workers or os.cpu_count() or 1, len(todo))  # a cluster's: unknown

    def finished(res: dict):
        nonlocal ended, trained
        if "error" in res:
            failed.append(res)
            if bar is not None:
                bar.write(f"failed: {Path(res['out']).name}: {res['error']}")
        if bar is not None:
            bar.update(1)
            bar.set_postfix(running=state["running"], failed=len(failed))
            if bar.disable:  # not a terminal: a grid of hours logged to a file says where it is
                ended += 1
                trained += "error" not in res  # a run that fails at once says nothing of the time a run takes
                # the rate of runs ended is the throughput only once each worker has ended one
                left = ((time.monotonic() - start) / trained * (len(todo) - ended)
                        if trained and (pool_size is None or ended >= pool_size) else None)
                print(f"grid: {total - len(todo) + ended}/{total} runs ended ({Path(res['out']).name} "
                      f"{'failed' if 'error' in res else 'finished'}; {len(failed)} failed so far)"
                      + ("" if left is None else f", about {_duration(left)} left"), file=sys.stderr, flush=True)

    if todo:
        runner = _run_ray if backend == "ray" else _run_local
        runner(todo, workers or os.cpu_count() or 1, address, finished, state)
    if bar is not None:
        bar.close()
    return {"total": total, "done": total - len(failed), "failed": len(failed), "ran": len(todo),
            "reused": waiting - len(todo)}


def _duration(seconds: float) -> str:
    if seconds < 59.5:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def _worker_setup() -> None:
    """A pool worker: dies with its parent (a killed grid leaves no run training on), and
    leaves Ctrl-C to the parent, which stops every worker at once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG (Linux)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _run_local(todo, workers, address, finished, state):
    if address:
        raise ExtlearnError("is for the ray backend", setting="address")
    n = min(workers, len(todo))
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _interrupt) if main else None  # SIGTERM stops the grid as Ctrl-C does
    pool = mp.get_context("spawn").Pool(n, initializer=_worker_setup)
    try:
        left = len(todo)
        state["running"] = n
        for res in pool.imap_unordered(run_one, todo):
            left -= 1
            state["running"] = min(n, left)
            finished(res)
        pool.close()
        pool.join()
    except BaseException:  # Ctrl-C, SIGTERM: every worker now; each unfinished run resumes from its checkpoint
        for p in pool._pool:  # a paused worker (kill -STOP) would hold its SIGTERM, and terminate() would wait forever
            with contextlib.suppress(ProcessLookupError, TypeError):
                os.kill(p.pid, signal.SIGCONT)
        pool.terminate()
        pool.join()
        raise
    finally:
        if main:
            signal.signal(signal.SIGTERM, old)


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail in seconds, not after Ray's minutes of retries, when nothing listens there."""
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ExtlearnError(f"{address!r}: expected HOST:PORT, ray://HOST:PORT or auto", setting="address")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise ExtlearnError(f"{address}: no Ray cluster reachable there ({e.strerror or e})",
                            setting="address") from None


def _run_ray(todo, workers, address, finished, state):
    try:
        import ray
    except ImportError:
        raise ExtlearnError("ray needs Ray: pip install 'extlearn[ray]'", setting="backend") from None
    try:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, log_to_driver=False, include_dashboard=False)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise ExtlearnError(f"{address}: cannot connect to a Ray cluster ({first_line(e)})",
                            setting="address") from None
    try:
        remote = ray.remote(num_cpus=1)(run_one)
        pending = [remote.remote(a) for a in todo]
        while pending:
            state["running"] = min(len(pending), int(ray.cluster_resources().get("CPU", 1)))
            done, pending = ray.wait(pending, num_returns=1, timeout=5)
            for ref in done:
                finished(ray.get(ref))
    finally:
        ray.shutdown()
