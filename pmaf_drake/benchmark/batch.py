"""Batch runner: scenes × planners in worker processes (or on Ray), one CSV row per run.

A task is ``(scenario YAML text, planner kind, mode, seed)``: the worker loads the scenario from the
text and builds its own diagram (Drake diagrams do not pickle). Tasks run

* serially in this process (``workers=0``; timeouts by ``SIGALRM``, which cannot interrupt a long
  C++ call such as ``Simulator.AdvanceTo`` — use workers for real timeouts);
* in a pool of ``workers`` long-lived processes started with the ``spawn`` context (no fork: Drake
  and fork do not mix). Each worker runs one task at a time; a task that exceeds ``timeout_s`` wall
  seconds gets its worker terminated (then killed) and replaced, and a worker that dies (segfault,
  ``os._exit``) is replaced too; both are recorded as failed rows and the batch goes on. This is the
  part ``concurrent.futures.ProcessPoolExecutor`` cannot do (a dead worker breaks the whole pool,
  a hung one cannot be killed alone);
* on Ray (``ray_address``: an address, or ``"local"`` for ``ray.init()`` without one), the same
  task function as a ``ray.remote``; at most ``workers`` (default: the cluster's CPUs) tasks are in
  flight so a task's deadline starts when it starts, and a task past its deadline is cancelled with
  ``ray.cancel(force=True)``.

Rows are returned in task order whatever the completion order, so a serial run, a pool run and a
Ray run of the same tasks give the same rows (timing columns aside).
"""
from __future__ import annotations

import csv
import dataclasses
import importlib
import json
import math
import multiprocessing
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from multiprocessing.connection import wait as mp_wait
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

import numpy as np

DEFAULT_RUN_FN = "pmaf_drake.runner:run"
PLANNERS = ("cfp", "cf", "mfi", "apf")
STATIC_SCENES = ("dual_arm_static_1", "dual_arm_static_2", "dual_arm_trap")
# Columns every row has, first, in this order.
BASE_COLUMNS = ("task", "scene", "scene_set", "planner", "mode", "seed", "status", "error", "task_wall_s")
# Columns that legitimately differ between identical runs (excluded from determinism comparisons).
TIMING_PREFIXES = ("timing.", "task_wall_s")


@dataclass
class Task:
    """One run. ``yaml_text`` is the full scenario; ``planner`` and ``seed`` override its fields."""

    index: int
    scene: str
    yaml_text: str
    planner: str
    mode: str
    seed: int
    run_fn: str = DEFAULT_RUN_FN
    # YAML merged on top of the scenario (e.g. '{duration: 20}'), applied before planner/seed.
    overrides: Optional[str] = None
    # Directory to save this run's per-agent cost log (agent_costs.npz) in; None = don't.
    log_dir: Optional[str] = None
    # "dynamic" (some obstacle moves: Table III) or "static" (Table IV).
    scene_set: str = "dynamic"

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# ----------------------------------------------------------------------------------------------
# The task function (runs in the worker)
# ----------------------------------------------------------------------------------------------


def resolve_run_fn(spec) -> Callable:
    """``"package.module:function"`` → the function (a callable is returned as is)."""
    if callable(spec):
        return spec
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"run function must be 'module:function' or a callable, got {spec!r}")
    mod, _, name = spec.partition(":")
    fn = importlib.import_module(mod)
    for part in name.split("."):
        fn = getattr(fn, part)
    if not callable(fn):
        raise ValueError(f"run function {spec!r} is not callable")
    return fn


def run_fn_spec(fn) -> str:
    """The importable ``module:qualname`` of a top-level function (what a worker process can load)."""
    if isinstance(fn, str):
        resolve_run_fn(fn)
        return fn
    mod, qual = getattr(fn, "__module__", None), getattr(fn, "__qualname__", "")
    if not mod or "<" in qual:
        raise ValueError(f"run function {fn!r} must be a top-level function of an importable module")
    return f"{mod}:{qual}"


def _scalar(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    return v


def flatten_metrics(metrics: dict, prefix: str = "") -> dict:
    """Nested dicts → dotted keys; short lists of scalars → ``key.0``, ``key.1``...; scalars kept."""
    out = {}
    for k, v in metrics.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_metrics(v, key + "."))
        elif isinstance(v, (list, tuple, np.ndarray)):
            arr = list(np.asarray(v, dtype=object).ravel()) if not isinstance(v, (list, tuple)) else list(v)
            if len(arr) <= 16 and all(x is None or isinstance(x, (bool, int, float, str, np.generic)) for x in arr):
                for i, x in enumerate(arr):
                    out[f"{key}.{i}"] = _scalar(x)
        elif v is None or isinstance(v, (bool, int, float, str, np.generic)):
            out[key] = _scalar(v)
    return out


def merge_yaml(text: str, overrides: str) -> str:
    """``overrides`` merged on ``text`` like ``load_scenario`` merges (dicts by key, lists replaced);
    the overrides are parsed and type-checked as a ``--scenario_text`` is (``scenario._parse_yaml``)."""
    import yaml

    from pmaf_drake.scenario import _parse_yaml, deep_merge

    base = yaml.safe_load(text) or {}
    return yaml.safe_dump(deep_merge(base, _parse_yaml(overrides, "--scenario_text")), sort_keys=False)


def _failure_row(task: dict, status: str, reason: str, wall: Optional[float]) -> dict:
    row = {"task": task["index"], "scene": task["scene"], "scene_set": task.get("scene_set", "dynamic"),
           "planner": task["planner"], "mode": task["mode"], "seed": task["seed"], "status": status,
           "error": reason, "task_wall_s": wall, "success": False, "failure_reason": f"{status}: {reason}"}
    return row


def derived_failure_reason(row: dict) -> str:
    """A reason for a failed run whose metrics give none (point-mass mode), from its flat metrics."""
    reasons = []
    if row.get("reached_goal") is False:
        reasons.append("timeout: goal not reached within duration")
    cp = row.get("control_point_clearance_m")
    if isinstance(cp, (int, float)) and cp < 0:
        reasons.append("control sphere entered an obstacle")
    if row.get("joint_limit_violation") is True:
        reasons.append("joint limit violated")
    return "; ".join(reasons) or "unsuccessful (no reason in the metrics)"


class _Alarm(Exception):
    pass


def execute_task(task) -> dict:
    """Loads the scenario from the task's YAML, runs it, returns the flat CSV row (never raises)."""
    if isinstance(task, Task):
        task = task.to_dict()
    t0 = time.perf_counter()
    try:
        from pmaf_drake.scenario import load_scenario, validate_scenario

        text = task["yaml_text"]
        if task.get("overrides"):
            text = merge_yaml(text, task["overrides"])
        scenario = load_scenario(text=text, validate=False)
        scenario.planner.kind = task["planner"]
        scenario.seed = int(task["seed"])
        validate_scenario(scenario)
        run = resolve_run_fn(task["run_fn"])
        result = run(scenario, mode=task["mode"], plots=False)
        metrics = result.metrics if hasattr(result, "metrics") else dict(result)
        row = {"task": task["index"], "scene": task["scene"], "scene_set": task.get("scene_set", "dynamic"),
               "planner": task["planner"], "mode": task["mode"], "seed": task["seed"], "status": "ok",
               "error": None, "task_wall_s": None}
        flat = flatten_metrics(metrics)
        for k in ("scenario", "planner", "mode"):
            flat.pop(k, None)
        row.update(flat)
        if row.get("success") is False and not row.get("failure_reason"):
            row["failure_reason"] = derived_failure_reason(row)
        if task.get("log_dir"):
            _save_cost_log(getattr(result, "logs", None) or {}, task)
    except _Alarm:
        raise
    except BaseException as e:  # noqa: BLE001 - a task must never take the batch down
        if isinstance(e, KeyboardInterrupt):
            raise
        tb = traceback.format_exc(limit=-3)
        row = _failure_row(task, "error", f"{type(e).__name__}: {e}".strip()[:500], None)
        row["traceback"] = tb[-2000:]
    row["task_wall_s"] = time.perf_counter() - t0
    return row


def _save_cost_log(logs, task) -> None:
    from pmaf_drake.benchmark.report import extract_agent_costs

    found = extract_agent_costs(logs)
    if found is None:
        return
    t, costs, best = found
    out = Path(task["log_dir"])
    out.mkdir(parents=True, exist_ok=True)
    names = logs.get("heuristics") if isinstance(logs, dict) else None
    names = [str(n) for n in names] if names is not None and len(names) == costs.shape[1] else []
    np.savez_compressed(out / f"{task['scene']}__{task['planner']}__agent_costs.npz", t=t, costs=costs,
                        best=best if best is not None else np.array([]), names=np.array(names, dtype=str))


# ----------------------------------------------------------------------------------------------
# Progress bar (plain text on stderr)
# ----------------------------------------------------------------------------------------------


class Progress:
    """The batch's progress bar, drawn by tqdm: ``12/40 [01:02<02:25, ok=10, fail=2]``.

    On a terminal the bar is redrawn in place; otherwise a line is printed every ``every`` percent
    (and at the end), so logs stay short. ``clock`` times the elapsed time and the ETA of those lines.
    """

    def __init__(self, total: int, stream=None, every: float = 10.0, enabled: bool = True,
                 clock: Callable[[], float] = time.monotonic):
        self.total = int(total)
        self.stream = stream if stream is not None else sys.stderr
        self.every = every
        self.enabled = enabled
        self.clock = clock
        self.t0 = clock()
        self.done = self.ok = self.failed = 0
        self._last_pct = -1e9
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.bar = None
        if enabled and self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, file=self.stream, unit="run", dynamic_ncols=True)

    def eta(self) -> Optional[float]:
        if self.done == 0:
            return None
        elapsed = self.clock() - self.t0
        return elapsed / self.done * (self.total - self.done)

    def line(self) -> str:
        from tqdm import tqdm

        return tqdm.format_meter(self.done, self.total, self.clock() - self.t0, unit="run",
                                 postfix=f"ok={self.ok}, fail={self.failed}", ncols=100)

    def update(self, row: Optional[dict] = None) -> None:
        self.done += 1
        if row is not None:
            if row.get("status") == "ok":
                self.ok += 1
            else:
                self.failed += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix(ok=self.ok, fail=self.failed, refresh=False)
            self.bar.update(1)
            if self.done >= self.total:
                self.bar.close()
            return
        pct = 100.0 * self.done / max(self.total, 1)
        if pct - self._last_pct >= self.every or self.done >= self.total:
            self.stream.write(self.line() + "\n")
            self._last_pct = pct
            self.stream.flush()

    def start(self) -> None:
        if self.enabled:
            self.stream.write(f"running {self.total} tasks\n")
            self.stream.flush()


# ----------------------------------------------------------------------------------------------
# Executors
# ----------------------------------------------------------------------------------------------


def _alarm_handler(signum, frame):
    raise _Alarm()


def run_serial(tasks: Sequence[Task], timeout_s: Optional[float] = None, progress: Optional[Progress] = None,
               on_row: Optional[Callable[[dict], None]] = None) -> list[dict]:
    """Runs the tasks one after the other in this process."""
    rows = []
    use_alarm = timeout_s is not None and hasattr(signal, "setitimer")
    for task in tasks:
        td = task.to_dict() if isinstance(task, Task) else task
        t0 = time.perf_counter()
        old = signal.signal(signal.SIGALRM, _alarm_handler) if use_alarm else None
        try:
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, float(timeout_s))
            row = execute_task(td)
        except _Alarm:
            row = _failure_row(td, "timeout", f"exceeded {timeout_s} s wall time", time.perf_counter() - t0)
        finally:
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
                signal.signal(signal.SIGALRM, old)
        rows.append(row)
        if on_row:
            on_row(row)
        if progress:
            progress.update(row)
    return rows


def _worker_main(conn) -> None:
    """Worker process: import once, say ready, then run tasks until told to stop (None)."""
    try:
        import pmaf_drake.scenario  # noqa: F401  (the heavy imports, before the first deadline)
    except Exception:  # noqa: BLE001 - reported by the first task instead
        pass
    conn.send(("ready", os.getpid()))
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        conn.send(("row", execute_task(task)))


class _Slot:
    def __init__(self, ctx):
        self.parent, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.ready = False
        self.task = None
        self.deadline = None
        self.t_start = None

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(2.0)
            if self.proc.is_alive():
                self.proc.kill()
                self.proc.join(2.0)
        try:
            self.parent.close()
        except OSError:
            pass

    def stop(self) -> None:
        try:
            self.parent.send(None)
        except (OSError, BrokenPipeError):
            pass
        self.proc.join(5.0)
        self.kill()


def run_pool(tasks: Sequence[Task], workers: int = 2, timeout_s: Optional[float] = None,
             progress: Optional[Progress] = None, on_row: Optional[Callable[[dict], None]] = None,
             start_method: str = "spawn", startup_timeout_s: float = 300.0) -> list[dict]:
    """Runs the tasks on ``workers`` spawned processes; rows in task order."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1 for a pool (0 = serial), got {workers}")
    if start_method not in ("spawn", "forkserver"):
        raise ValueError(f"start_method must be 'spawn' or 'forkserver' (Drake and fork do not mix), got {start_method!r}")
    ctx = multiprocessing.get_context(start_method)
    pending = [t.to_dict() if isinstance(t, Task) else t for t in tasks][::-1]
    results: dict[int, dict] = {}
    slots = [_Slot(ctx) for _ in range(min(workers, len(pending)))]
    spawned_at = {id(s): time.monotonic() for s in slots}

    def record(row):
        results[row["task"]] = row
        if on_row:
            on_row(row)
        if progress:
            progress.update(row)

    def replace(i):
        slots[i].kill()
        if pending:
            slots[i] = _Slot(ctx)
            spawned_at[id(slots[i])] = time.monotonic()
        else:
            slots[i] = None

    try:
        while pending or any(s is not None and s.task is not None for s in slots):
            # Hand out work to idle, ready workers.
            for s in slots:
                if s is not None and s.ready and s.task is None and pending:
                    s.task = pending.pop()
                    s.t_start = time.monotonic()
                    s.deadline = s.t_start + timeout_s if timeout_s else None
                    s.parent.send(s.task)
            # Retire idle workers once nothing is left.
            for i, s in enumerate(slots):
                if s is not None and s.ready and s.task is None and not pending:
                    s.stop()
                    slots[i] = None
            live = [s for s in slots if s is not None]
            if not live:
                if pending:  # cannot happen (replace() spawns while work is pending)
                    raise RuntimeError("no live workers while tasks are pending")
                break
            now = time.monotonic()
            deadlines = [s.deadline for s in live if s.deadline is not None]
            wait_s = max(0.0, min(deadlines) - now) if deadlines else 1.0
            ready = mp_wait([s.parent for s in live] + [s.proc.sentinel for s in live], timeout=min(wait_s, 1.0))
            for i, s in enumerate(slots):
                if s is None:
                    continue
                dead = False
                if s.parent in ready:
                    try:
                        kind, payload = s.parent.recv()
                    except (EOFError, OSError):
                        dead = True
                    else:
                        if kind == "ready":
                            s.ready = True
                        elif kind == "row":
                            record(payload)
                            s.task = s.deadline = None
                        continue
                if dead or (s.proc.sentinel in ready and not s.proc.is_alive()):
                    s.proc.join(1.0)
                    code = s.proc.exitcode
                    if s.task is not None:
                        record(_failure_row(s.task, "crashed", f"worker process died (exit code {code})",
                                            time.monotonic() - s.t_start))
                    elif not s.ready:
                        raise RuntimeError(f"a worker process died while starting (exit code {code})")
                    replace(i)
                    continue
                now = time.monotonic()
                if s.task is not None and s.deadline is not None and now >= s.deadline:
                    record(_failure_row(s.task, "timeout", f"exceeded {timeout_s} s wall time; worker killed",
                                        now - s.t_start))
                    replace(i)
                    continue
                if not s.ready and now - spawned_at[id(s)] > startup_timeout_s:
                    raise RuntimeError(f"a worker process did not start within {startup_timeout_s} s")
    finally:
        for s in slots:
            if s is not None:
                s.kill()
    return [results[k] for k in sorted(results)]


def _ray_runtime_env(local: bool) -> dict:
    import pmaf_drake

    if local:
        paths = [p for p in sys.path if p and os.path.isdir(p)]
        cwd = os.getcwd()
        if cwd not in paths:
            paths.insert(0, cwd)
        return {"env_vars": {"PYTHONPATH": os.pathsep.join(paths)}}
    mods = [pmaf_drake]
    try:
        import pmaf_drake_models

        mods.append(pmaf_drake_models)
    except ImportError:
        pass
    return {"py_modules": mods}


def run_ray(tasks: Sequence[Task], address: str = "local", workers: Optional[int] = None,
            timeout_s: Optional[float] = None, progress: Optional[Progress] = None,
            on_row: Optional[Callable[[dict], None]] = None) -> list[dict]:
    """Runs the tasks as Ray tasks; ``address='local'`` starts a local Ray (``ray.init()``)."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs Ray: pip install 'pmaf-drake[ray]' (or pip install ray)") from None
    local = address in (None, "", "local")
    started = False
    if not ray.is_initialized():
        if local:
            kwargs = dict(runtime_env=_ray_runtime_env(True), include_dashboard=False, log_to_driver=False,
                          logging_level="warning")
            if workers:
                kwargs["num_cpus"] = int(workers)
            ray.init(**kwargs)
        else:  # a cluster (GCS "host:port", "auto", or a "ray://" client address): only what all accept
            ray.init(address=address, runtime_env=_ray_runtime_env(False))
        started = True
    try:
        in_flight_max = int(workers) if workers else max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_task)
        pending = [t.to_dict() if isinstance(t, Task) else t for t in tasks][::-1]
        running = {}  # ref -> (task, t_start)
        results = {}

        def record(row):
            results[row["task"]] = row
            if on_row:
                on_row(row)
            if progress:
                progress.update(row)

        while pending or running:
            while pending and len(running) < in_flight_max:
                td = pending.pop()
                running[remote.remote(td)] = (td, time.monotonic())
            refs = list(running)
            done, _ = ray.wait(refs, num_returns=1, timeout=1.0)
            for ref in done:
                td, t0 = running.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as e:  # noqa: BLE001 - a worker crash or a Ray error
                    row = _failure_row(td, "crashed", f"{type(e).__name__}: {str(e)[:300]}", time.monotonic() - t0)
                record(row)
            if timeout_s:
                now = time.monotonic()
                for ref, (td, t0) in list(running.items()):
                    if now - t0 > timeout_s:
                        ray.cancel(ref, force=True)
                        running.pop(ref)
                        record(_failure_row(td, "timeout", f"exceeded {timeout_s} s wall time; Ray task cancelled",
                                            now - t0))
        return [results[k] for k in sorted(results)]
    finally:
        if started:
            ray.shutdown()


def run_tasks(tasks: Sequence[Task], workers: int = 2, timeout_s: Optional[float] = None,
              ray_address: Optional[str] = None, progress: Optional[Progress] = None,
              on_row: Optional[Callable[[dict], None]] = None) -> list[dict]:
    """Serial (``workers=0``), pool, or Ray (``ray_address`` given) execution."""
    if timeout_s is not None and not (timeout_s > 0):
        raise ValueError(f"timeout must be > 0 seconds, got {timeout_s}")
    if progress:
        progress.start()
    if ray_address:
        return run_ray(tasks, ray_address, workers or None, timeout_s, progress, on_row)
    if workers == 0:
        return run_serial(tasks, timeout_s, progress, on_row)
    return run_pool(tasks, workers, timeout_s, progress, on_row)


# ----------------------------------------------------------------------------------------------
# Building tasks, CSV
# ----------------------------------------------------------------------------------------------


def make_tasks(scenes: Sequence, planners: Sequence[str] = PLANNERS, mode: str = "point_mass",
               run_fn=DEFAULT_RUN_FN, overrides: Optional[str] = None, log_dir: Optional[str] = None,
               log_scenes: Iterable[str] = (), log_planners: Iterable[str] = ("cfp",)) -> list[Task]:
    """Scene-major task list. ``scenes``: Scenario objects or (name, yaml_text, seed) triples."""
    from pmaf_drake.planning.config import PLANNER_KINDS
    from pmaf_drake.scenario import Scenario, scenario_to_yaml

    from pmaf_drake.runner import MODES

    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    for p in planners:
        if p not in PLANNER_KINDS:
            raise ValueError(f"unknown planner {p!r}; choose from {', '.join(PLANNER_KINDS)}")
    spec = run_fn_spec(run_fn)
    log_scenes, log_planners = set(log_scenes), set(log_planners)
    tasks = []
    names = set()
    for sc in scenes:
        if isinstance(sc, Scenario):
            name, text, seed = sc.name, scenario_to_yaml(sc), sc.seed
        else:
            name, text, seed = sc
        if name in names:
            raise ValueError(f"two scenes are named {name!r}; scene names must be unique in a batch")
        names.add(name)
        kind = scene_set_of(text)
        for p in planners:
            ld = log_dir if (log_dir and name in log_scenes and p in log_planners) else None
            tasks.append(Task(index=len(tasks), scene=name, yaml_text=text, planner=p, mode=mode, seed=int(seed),
                              run_fn=spec, overrides=overrides, log_dir=ld, scene_set=kind))
    return tasks


def scene_set_of(yaml_text: str) -> str:
    """"dynamic" when some obstacle of the scenario YAML has a nonzero velocity, else "static"."""
    import yaml

    data = yaml.safe_load(yaml_text) or {}
    for o in data.get("obstacles") or []:
        if any(float(v) != 0.0 for v in (o.get("velocity") or [])):
            return "dynamic"
    return "static"


def csv_columns(rows: Sequence[dict]) -> list[str]:
    cols = list(BASE_COLUMNS)
    seen = set(cols)
    for row in rows:
        for k in row:
            if k not in seen and k != "traceback":
                cols.append(k)
                seen.add(k)
    return cols


def _csv_value(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return v


def write_csv(rows: Sequence[dict], path: str | Path) -> Path:
    path = Path(path)
    cols = csv_columns(rows)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([_csv_value(r.get(c)) for c in cols])
    return path


def _parse_cell(s: str):
    if s == "":
        return None
    if s in ("True", "False"):
        return s == "True"
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def read_csv(path: str | Path) -> list[dict]:
    with Path(path).open(newline="") as f:
        return [{k: _parse_cell(v) for k, v in r.items()} for r in csv.DictReader(f)]


def comparable(row: dict) -> dict:
    """The row without its timing columns (what must be identical between serial, pool and Ray)."""
    return {k: v for k, v in row.items() if not k.startswith(TIMING_PREFIXES) and k != "traceback"}


def read_jsonl(path: str | Path) -> list[dict]:
    """Rows of a results.jsonl (possibly of an unfinished batch), in task order."""
    rows = []
    for line in Path(path).read_text().splitlines():
        line = line.strip()
        if line:
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a line cut off by a crash
    return sorted(rows, key=lambda r: r.get("task", 0))


class JsonlWriter:
    """Appends each finished row to a JSON-lines file (a crash-safe record of a long batch)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.f = self.path.open("w")

    def __call__(self, row: dict) -> None:
        self.f.write(json.dumps(row, default=str) + "\n")
        self.f.flush()

    def close(self) -> None:
        self.f.close()
