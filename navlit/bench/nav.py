"""Chapter 5: frames/s of navlit's first-person maze world against ViZDoom and MiniWorld, and
end-to-end training throughput (``python -m navlit.bench nav [--json] [--quick]``).

Rows (``metric``):

* ``env_fps`` — one :class:`navlit.nav.env.NavMazeEnv`, 84×84 RGB + per-pixel depth, random
  actions, ``step`` including rendering and the automatic episode resets, on **one core, one
  thread** (this thread pinned to one CPU, numba and torch set to one thread).
* ``vec_env_fps`` — :class:`navlit.nav.env.VecNavMazeEnv` env-steps/s, same content, same single
  core (so it is already "per core").
* ``train_steps_per_s`` — env-steps/s of the A2C training entry point
  (:func:`navlit.nav.a2c.train`) end to end (rollout, model, losses, optimiser) on all the cores
  of this process (2 here: one synchronous worker per core), timed over a fixed number of updates
  after a warm-up episode; ``train_steps_per_s_1_worker`` the same with one worker, and
  ``a3c_steps_per_s`` the asynchronous trainer (:mod:`navlit.nav.a3c`) on the same envs and
  cores (full mode only).
* ``vizdoom_fps`` / ``miniworld_fps`` — the peers, in this process, headless, one env, one core,
  RGB + depth buffer, random actions, resets included; or ``value`` None with
  ``status: "not available: <reason>"`` (not installed, cannot render headless, ...).
* ``peers`` — ``{peer: frames/s or "not available: ..."}``; ``ratio_vs_fastest_peer`` —
  ``env_fps`` / the fastest peer whose frames passed the output check (finite, expected shape,
  depth not constant); ``cpu_ratio`` the same on CPU time; ``meets_target`` needs both >= 5.

``ratio_interleaved_vizdoom`` (full mode, where ViZDoom runs) times navlit's env and ViZDoom in
back-to-back pairs on the same core, so both see the same load: the fair wall-clock ratio on a
shared machine.

Every measured row also holds ``load_avg_1m``, the machine's 1-minute load average just before it
(the machine is shared: compare the wall-clock rates with it in mind).

Like for like: every env is driven by the same loop (pre-drawn random actions; step; read RGB
and depth; reset when the episode ends), warmed up, then timed with :func:`navlit.results.timer`
(median of >= 3 repeats, ``min``/``max`` the spread) on the wall clock. Beside it, ``cpu_rate``
counts the same steps per CPU second of this process and its child processes (ViZDoom's engine
runs in one; MiniWorld renders in Mesa's llvmpipe, in this thread with ``LP_NUM_THREADS=0``):
on a shared machine other work lowers the wall-clock rates, not these. ViZDoom's smallest
resolution is 160×120 (2.7× the pixels of 84×84); the row says so and gives Mpixel/s as well.

The peers are optional (``pip install -e ".[bench]"`` or ``make peers``); nothing else needs them.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import time

import numpy as np

from ..results import timer

#: issue 13's targets
TARGET_ENV_FPS = 20_000
TARGET_RATIO = 5.0
TARGET_TRAIN_STEPS = 1_000

_INSTALL = {"vizdoom": "pip install vizdoom==1.3.2 (or make peers)",
            "miniworld": "pip install miniworld==2.1.0 (or make peers)"}


class _Unavailable(Exception):
    """A peer that cannot be measured here: a short ``reason`` (the ``peers`` entry) and the
    ``detail`` (the peer's own row)."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason} ({detail})" if detail else reason)
        self.reason, self.detail = reason, detail


# ------------------------------------------------------------------------------------ helpers
@contextlib.contextmanager
def _cores(n: int | None):
    """Pin this thread (and the threads / processes it starts) to ``n`` CPUs (None: all of them)
    and numba and torch to as many threads; restored on exit."""
    old_aff = os.sched_getaffinity(0)
    cpus = sorted(old_aff)
    n = len(cpus) if n is None else min(n, len(cpus))
    import numba

    old_nb = numba.get_num_threads()
    torch = _maybe_torch()
    old_t = torch.get_num_threads() if torch is not None else None
    try:
        os.sched_setaffinity(0, set(cpus) if n == len(cpus) else set(_idlest_cpus(cpus, n)))
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
        if torch is not None:
            torch.set_num_threads(n)
        yield n
    finally:
        os.sched_setaffinity(0, old_aff)
        numba.set_num_threads(old_nb)
        if torch is not None:
            torch.set_num_threads(old_t)


def _idle_ticks(cpus) -> dict[int, int]:
    out = {}
    try:
        with open("/proc/stat") as fh:
            for line in fh:
                name, *f = line.split()
                if name.startswith("cpu") and name[3:].isdigit() and int(name[3:]) in cpus:
                    out[int(name[3:])] = int(f[3]) + int(f[4])  # idle + iowait
    except (OSError, ValueError, IndexError):
        pass
    return out


def _idlest_cpus(cpus, n: int, window_s: float = 0.2) -> list[int]:
    """The ``n`` CPUs of ``cpus`` with the most idle time over ``window_s`` (``/proc/stat``): on a
    shared machine the single-core measurements run where the other work is not."""
    a = _idle_ticks(cpus)
    time.sleep(window_s)
    b = _idle_ticks(cpus)
    return sorted(cpus, key=lambda c: b.get(c, 0) - a.get(c, 0), reverse=True)[:n]


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send what is written to file descriptor 1 (Python prints and C libraries alike) to
    stderr, so that ``--json`` output stays one JSON object (MiniWorld prints on stdout)."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _maybe_torch():
    import sys

    return sys.modules.get("torch")


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "?"


def check_frame(rgb, depth, shape: tuple[int, int]) -> None:
    """Raise ``ValueError`` unless ``rgb`` is a (H, W, 3) uint8 image and ``depth`` a finite,
    not constant (H, W) or (H, W, 1) map, (H, W) = ``shape``: the output check done on every
    env before its frames/s is compared."""
    rgb, depth = np.asarray(rgb), np.asarray(depth)
    if rgb.shape != (*shape, 3) or rgb.dtype != np.uint8:
        raise ValueError(f"rgb has shape {rgb.shape} {rgb.dtype}, expected {(*shape, 3)} uint8")
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.shape != shape:
        raise ValueError(f"depth has shape {depth.shape}, expected {shape}")
    if not np.isfinite(depth.astype(np.float64)).all():
        raise ValueError("depth has non-finite values")
    if float(np.ptp(depth)) == 0.0:
        raise ValueError("depth is constant (no depth buffer?)")


def _cpu_seconds() -> float:
    """CPU seconds used so far by this process (all threads) and its live child processes
    (ViZDoom's engine runs in one), from ``/proc``."""
    total = time.process_time()
    tick = os.sysconf("SC_CLK_TCK")
    for task in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{task}/children") as fh:
                kids = fh.read().split()
        except OSError:
            continue
        for pid in kids:
            try:
                with open(f"/proc/{pid}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
                total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
            except (OSError, IndexError, ValueError):
                continue
    return total


def _time(fn, s: dict):
    """:func:`navlit.results.timer` (wall clock) of ``fn``, with the CPU seconds (process and
    children) of the timed calls: ``(Timing, cpu_s_per_call)``."""
    cpu = {"s": 0.0, "n": 0}

    def counted():
        c0 = _cpu_seconds()
        fn()
        cpu["s"] += _cpu_seconds() - c0
        cpu["n"] += 1

    t = timer(counted, min_time=s["min_time"], repeats=s["repeats"])
    return t, cpu["s"] / max(cpu["n"], 1)


def _fps_row(metric: str, timing, steps: int, unit: str = "frames/s", **extra) -> dict:
    """Row of a rate: ``steps`` per timed call; ``timing`` from :func:`_time`. ``value`` is the
    median over the repeats (wall clock), ``min``/``max`` the spread, ``cpu_rate`` the same steps
    per CPU second (this process and its children: what other work on the machine does not
    inflate)."""
    t, cpu_s = timing
    med, lo, hi = steps / t.median, steps / t.max, steps / t.min
    return {"metric": metric, "value": med, "unit": unit, "min": lo, "max": hi,
            "spread_pct": 100 * (hi - lo) / med, "repeats": t.repeats,
            "cpu_rate": steps / cpu_s if cpu_s > 0 else None, **extra}


def _missing_row(metric: str, reason: str, unit: str = "frames/s", **extra) -> dict:
    return {"metric": metric, "value": None, "unit": unit, "status": f"not available: {reason}", **extra}


def _drive(step, reset, n_actions: int, chunk: int, seed: int = 0):
    """A function running ``chunk`` random-action steps of an env (``step(a) -> done``)."""
    actions = np.random.default_rng(seed).integers(0, n_actions, 4096)
    k = [0]

    def run_chunk():
        i = k[0]
        for _ in range(chunk):
            if step(int(actions[i])):
                reset()
            i = (i + 1) & 4095
        k[0] = i

    return run_chunk


# ------------------------------------------------------------------------------------- navlit
def _sizes(quick: bool) -> dict:
    if quick:
        return dict(chunk=100, min_time=0.05, repeats=3, n_envs=8, vec_chunk=10, train_envs=2, train_updates=2)
    return dict(chunk=1000, min_time=1.0, repeats=5, n_envs=64, vec_chunk=50, train_envs=16, train_updates=20)


def env_fps(quick: bool = False) -> dict:
    """``env_fps`` row: one :class:`NavMazeEnv`, one core, one thread."""
    s = _sizes(quick)
    from ..nav import env as nav_env

    env = nav_env.NavMazeEnv()
    obs, info = env.reset(seed=0)
    check_frame(obs, info["depth"], (84, 84))
    last = {}

    def step(a):
        obs, r, term, trunc, info = env.step(a)
        last["obs"], last["depth"] = obs, info["depth"]
        return term or trunc

    fn = _drive(step, env.reset, 4, s["chunk"])
    with _cores(1):
        t = _time(fn, s)
    check_frame(last["obs"], last["depth"], (84, 84))
    return _fps_row("env_fps", t, s["chunk"], setup="NavMazeEnv.step, 84x84 RGB + depth, 1 core, 1 thread",
                    target=TARGET_ENV_FPS, meets_target=steps_ok(s["chunk"] / t[0].median, TARGET_ENV_FPS))


def vec_env_fps(quick: bool = False) -> dict:
    """``vec_env_fps`` row: :class:`VecNavMazeEnv` env-steps/s on one core."""
    s = _sizes(quick)
    from ..nav import env as nav_env, mazes

    n = s["n_envs"]
    venv = nav_env.VecNavMazeEnv(mazes.generate_maze_set(n=n, size=9, seed=0), n_envs=n, seed=0)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, (64, n))
    k = [0]
    last = {}

    def fn():
        for _ in range(s["vec_chunk"]):
            out = venv.step(actions[k[0]])
            k[0] = (k[0] + 1) % len(actions)
        last["obs"], last["depth"] = out[0], out[3]["depth"]

    with _cores(1):
        t = _time(fn, s)
    check_frame(last["obs"][0], last["depth"][0], (84, 84))
    return _fps_row("vec_env_fps", t, s["vec_chunk"] * n, unit="env-steps/s per core", n_envs=n,
                    setup=f"VecNavMazeEnv, {n} envs, 84x84 RGB + depth, 1 core")


def _cpu_now() -> float:
    """CPU seconds of this process and its (finished) children."""
    import resource

    return sum(u.ru_utime + u.ru_stime for u in (resource.getrusage(resource.RUSAGE_SELF),
                                               resource.getrusage(resource.RUSAGE_CHILDREN)))


def _train_setup(quick: bool):
    """The training benchmarks' common set-up: ``n`` envs per worker, ``k`` updates per episode,
    ``reps`` timed episodes, the A2C config, the episode length and ``make_env(rank)``."""
    from ..nav import a2c, env as nav_env, mazes

    s = _sizes(quick)
    n, k, reps = s["train_envs"], s["train_updates"], 3
    cfg = a2c.A2CConfig(seed=0)
    T = cfg.rollout * k
    env_cfg = nav_env.NavConfig(episode_steps=T)
    maze_set = mazes.generate_maze_set(n=n * 4, size=9, seed=0)

    def make_env(rank):
        return nav_env.VecNavMazeEnv(maze_set[rank * n:(rank + 1) * n], n_envs=n, config=env_cfg, seed=rank)

    return n, k, reps, cfg, T, make_env


def train_steps_per_s(quick: bool = False, workers: int | None = None) -> dict:
    """``train_steps_per_s`` row: env-steps/s of :func:`navlit.nav.a2c.train` end to end (rollout
    with rendering, model, losses, backward, Adam) with one synchronous worker per core of this
    process (``workers``, default all cores, 2 here), each on its own :class:`VecNavMazeEnv`.

    Episodes are cut to ``updates`` rollouts of 20 steps, so one episode is a fixed number of
    updates; the run is 1 warm-up episode + ``repeats`` timed ones, and the rate of each is the
    trainer's own per-episode wall clock (``history[i]["steps_per_s"]``: env reset included,
    process start-up and the warm-up episode not). ``cpu_rate``: all the run's env-steps per CPU
    second of this process and its workers (warm-up and start-up included); times ``workers`` it
    estimates the rate on idle cores."""
    import dataclasses

    from ..nav import a2c

    n, k, reps, cfg, T, make_env = _train_setup(quick)
    with _cores(None) as cores:
        w = cores if workers is None else workers
        cfg = dataclasses.replace(cfg, total_steps=(1 + reps) * w * n * T)
        c0 = _cpu_now()
        hist = a2c.train(cfg, make_env if w > 1 else make_env(0), workers=w, progress=False).history
        cpu_s = _cpu_now() - c0
    rates = np.array([h["steps_per_s"] for h in hist[1:]])
    med = float(np.median(rates))
    name = "train_steps_per_s" if workers is None else f"train_steps_per_s_{w}_worker{'s' * (w > 1)}"
    return {"metric": name, "value": med, "unit": "env-steps/s", "min": float(rates.min()), "max": float(rates.max()),
            "spread_pct": 100 * float(np.ptp(rates)) / med, "repeats": len(rates),
            "cpu_rate": hist[-1]["env_steps"] / cpu_s if cpu_s > 0 else None,
            "setup": f"a2c.train, {w} worker(s) x {n} envs, episodes of {k} updates x {cfg.rollout} steps, "
                     f"{cores} cores",
            "target": TARGET_TRAIN_STEPS, "meets_target": steps_ok(med, TARGET_TRAIN_STEPS)}


def a3c_steps_per_s(quick: bool = False) -> dict:
    """``a3c_steps_per_s`` row: env-steps/s of the asynchronous trainer :func:`navlit.nav.a3c.train`
    (the thesis' A3C: one process per core, Hogwild updates of a shared model) on the same envs,
    episodes and cores as ``train_steps_per_s``, so that the two trainers compare like for like.
    ``value`` is :func:`navlit.nav.a3c.throughput` (the sum of the workers' rates after their
    warm-up episode); ``cpu_rate`` all the run's env-steps per CPU second of this process and its
    workers."""
    import dataclasses

    from ..nav import a3c

    n, k, reps, cfg, T, make_env = _train_setup(quick)
    with _cores(None) as cores:
        cfg = dataclasses.replace(cfg, total_steps=(1 + reps) * cores * n * T)
        c0 = _cpu_now()
        hist = a3c.train(cfg, make_env, workers=cores, progress=False).history
        cpu_s = _cpu_now() - c0
    value = a3c.throughput(hist, skip=1)
    rates = np.array([r["worker_steps_per_s"] for r in hist])
    return {"metric": "a3c_steps_per_s", "value": value, "unit": "env-steps/s", "repeats": len(hist),
            "worker_rates_min": float(rates.min()), "worker_rates_max": float(rates.max()),
            "cpu_rate": hist[-1]["env_steps"] / cpu_s if cpu_s > 0 else None,
            "setup": f"a3c.train, {cores} worker process(es) x {n} envs, episodes of {k} updates x "
                     f"{cfg.rollout} steps, {cores} cores"}


def steps_ok(value: float | None, target: float) -> bool | None:
    return None if value is None else bool(value >= target)


# -------------------------------------------------------------------------------------- peers
@contextlib.contextmanager
def _vizdoom_game(chunk: int):
    """A started ViZDoom game (the settings of :func:`vizdoom_fps`) as ``(run_chunk, last,
    (h, w))``: ``run_chunk()`` runs ``chunk`` random-action steps, ``last`` holds the last RGB and
    depth buffers. Closed on exit; call it inside :func:`_cores` so the engine inherits the CPU."""
    try:
        import vizdoom as vzd
    except ImportError as exc:
        raise _Unavailable("vizdoom is not installed", f"{exc}; {_INSTALL['vizdoom']}") from exc
    w, h = 160, 120
    game = vzd.DoomGame()
    game.load_config(os.path.join(vzd.scenarios_path, "my_way_home.cfg"))
    game.set_window_visible(False)
    game.set_mode(vzd.Mode.PLAYER)
    game.set_screen_resolution(vzd.ScreenResolution.RES_160X120)
    game.set_screen_format(vzd.ScreenFormat.RGB24)
    game.set_depth_buffer_enabled(True)
    for opt in ("hud", "minimal_hud", "weapon", "crosshair", "decals", "particles", "effects_sprites",
                "messages", "corpses", "screen_flashes"):
        getattr(game, f"set_render_{opt}", lambda v: None)(False)
    game.set_episode_timeout(1200)
    try:
        game.init()
    except Exception as exc:  # noqa: BLE001 - the engine's own error says why
        raise _Unavailable("ViZDoom cannot start headless", f"{type(exc).__name__}: {exc}") from exc
    try:
        buttons = game.get_available_buttons()
        moves = np.eye(len(buttons), dtype=np.int32).tolist()
        last = {}

        def step(a):
            game.make_action(moves[a % len(moves)], 1)
            if game.is_episode_finished():
                return True
            st = game.get_state()
            last["obs"], last["depth"] = st.screen_buffer, st.depth_buffer
            return False

        yield _drive(step, game.new_episode, len(moves), chunk), last, (h, w)
    finally:
        game.close()


def _check_vizdoom(last, shape) -> None:
    try:
        check_frame(last["obs"], last["depth"], shape)
    except (ValueError, KeyError) as exc:
        raise _Unavailable("ViZDoom frames failed the output check", str(exc)) from exc


def vizdoom_fps(quick: bool = False) -> dict:
    """ViZDoom, headless (``window_visible`` False), 160×120 RGB24 + depth buffer, the
    ``my_way_home`` maze scenario, HUD / weapon / crosshair / effects off (its fastest frames),
    one env, one core."""
    s = _sizes(quick)
    with _cores(1), _stdout_to_stderr():  # the engine process starts in init(): it inherits the one CPU
        with _vizdoom_game(s["chunk"]) as (fn, last, (h, w)):
            t = _time(fn, s)
    _check_vizdoom(last, (h, w))
    row = _fps_row("vizdoom_fps", t, s["chunk"], peer=f"ViZDoom {_version('vizdoom')}",
                   setup=f"my_way_home, {w}x{h} RGB24 + depth (smallest ViZDoom resolution), "
                         "window off, 1 core")
    row["mpix_per_s"] = row["value"] * w * h / 1e6
    return row


def interleaved_vs_vizdoom(quick: bool = False, rounds: int | None = None) -> dict:
    """``ratio_interleaved_vizdoom`` row: navlit's one-env frames/s over ViZDoom's, timed back to
    back on the same core (a chunk of :class:`NavMazeEnv` steps, then a chunk of ViZDoom steps,
    ``rounds`` times), so that both see the same load; ``value`` is the median of the per-round
    wall-clock ratios (``min``/``max`` their spread), ``cpu_ratio`` the median of the same ratios
    in CPU time (process and children). On a shared machine the separate medians of ``env_fps``
    and ``vizdoom_fps`` may be taken under different loads; these pairs are not."""
    s = _sizes(quick)
    rounds = (3 if quick else 9) if rounds is None else int(rounds)
    from ..nav import env as nav_env

    env = nav_env.NavMazeEnv()
    env.reset(seed=0)
    ours_chunk = 10 * s["chunk"]  # ~10x faster per step: chunks of similar duration

    def step(a):
        obs, r, term, trunc, info = env.step(a)
        return term or trunc

    ours = _drive(step, env.reset, 4, ours_chunk)
    wall, cpu = [], []
    with _cores(1), _stdout_to_stderr():
        with _vizdoom_game(s["chunk"]) as (theirs, last, shape):
            ours()
            theirs()  # warm-up
            for _ in range(rounds):
                t0, c0 = time.perf_counter(), _cpu_seconds()
                ours()
                t1, c1 = time.perf_counter(), _cpu_seconds()
                theirs()
                t2, c2 = time.perf_counter(), _cpu_seconds()
                wall.append((ours_chunk / (t1 - t0)) / (s["chunk"] / (t2 - t1)))
                if c1 > c0 and c2 > c1:
                    cpu.append((ours_chunk / (c1 - c0)) / (s["chunk"] / (c2 - c1)))
    _check_vizdoom(last, shape)
    med = float(np.median(wall))
    return {"metric": "ratio_interleaved_vizdoom", "value": med, "unit": "x", "peer": "vizdoom",
            "min": float(np.min(wall)), "max": float(np.max(wall)), "repeats": len(wall),
            "cpu_ratio": float(np.median(cpu)) if cpu else None, "target": TARGET_RATIO,
            "meets_target": bool(min(med, float(np.median(cpu)) if cpu else med) >= TARGET_RATIO),
            "setup": f"{rounds} back-to-back pairs: {ours_chunk} NavMazeEnv steps, then {s['chunk']} ViZDoom "
                     "steps, 1 core"}


def miniworld_fps(quick: bool = False) -> dict:
    """MiniWorld ``MiniWorld-Maze-v0`` at 84×84 through pyglet's headless EGL context (Mesa
    llvmpipe, ``LP_NUM_THREADS=0``), RGB observation + the depth buffer of the same frame
    (``obs_fb.get_depth_map``: no second render), one env, one core."""
    s = _sizes(quick)
    import sys

    os.environ.setdefault("LP_NUM_THREADS", "0")  # read when Mesa creates the context
    with _cores(1), _stdout_to_stderr():
        try:
            import pyglet
        except ImportError as exc:
            raise _Unavailable("miniworld is not installed", f"pyglet: {exc}; {_INSTALL['miniworld']}") from exc
        if "pyglet.gl" not in sys.modules:
            pyglet.options["headless"] = True
        try:
            import miniworld  # noqa: F401  (registers the gymnasium ids; creates the GL context)
        except ImportError as exc:
            raise _Unavailable("miniworld is not installed", f"{exc}; {_INSTALL['miniworld']}") from exc
        except Exception as exc:  # noqa: BLE001 - pyglet's own error says why (no EGL, no display)
            raise _Unavailable("MiniWorld cannot create a headless OpenGL context",
                               f"pyglet headless = EGL: {type(exc).__name__}: {exc}") from exc
        import gymnasium as gym

        env = gym.make("MiniWorld-Maze-v0", obs_width=84, obs_height=84).unwrapped
        try:
            env.reset(seed=0)
            last = {}

            def step(a):
                obs, r, term, trunc, info = env.step(a)
                last["obs"], last["depth"] = obs, env.obs_fb.get_depth_map(0.04, 100.0)
                return term or trunc

            fn = _drive(step, env.reset, env.action_space.n, s["chunk"])
            t = _time(fn, s)
        finally:
            env.close()
    try:
        check_frame(last["obs"], last["depth"], (84, 84))
    except (ValueError, KeyError) as exc:
        raise _Unavailable("MiniWorld frames failed the output check", str(exc)) from exc
    from pyglet import gl

    renderer = gl.gl_info.get_renderer()
    return _fps_row("miniworld_fps", t, s["chunk"], peer=f"MiniWorld {_version('miniworld')}",
                    setup=f"MiniWorld-Maze-v0, 84x84 RGB + depth, EGL on {renderer}, 1 core")


PEERS = {"vizdoom": vizdoom_fps, "miniworld": miniworld_fps}


# ---------------------------------------------------------------------------------------- run
def _measure(metric: str, fn, quick: bool, unit: str) -> dict:
    """One row, with the 1-minute load average of the machine just before it was measured
    (``load_avg_1m``: the other work that slows the wall-clock rates down, not the CPU-time ones)."""
    load = round(os.getloadavg()[0], 2)
    try:
        row = fn(quick)
    except _Unavailable as exc:
        row = _missing_row(metric, str(exc), unit=unit)
        row["reason"] = exc.reason
    row.setdefault("load_avg_1m", load)
    return row


def run(quick: bool = False) -> list[dict]:
    rows = [_measure("env_fps", env_fps, quick, "frames/s"),
            _measure("vec_env_fps", vec_env_fps, quick, "env-steps/s per core"),
            _measure("train_steps_per_s", train_steps_per_s, quick, "env-steps/s")]
    if len(os.sched_getaffinity(0)) > 1 and not quick:
        rows.append(_measure("train_steps_per_s_1_worker", lambda q: train_steps_per_s(q, workers=1), quick,
                             "env-steps/s"))
        rows.append(_measure("a3c_steps_per_s", a3c_steps_per_s, quick, "env-steps/s"))
    peers = {}
    for name, fn in PEERS.items():
        row = _measure(f"{name}_fps", fn, quick, "frames/s")
        rows.append(row)
        peers[name] = row["value"] if row["value"] is not None else f"not available: {row.pop('reason')}"
    rows.append({"metric": "peers", "value": peers, "unit": "frames/s"})
    ours = rows[0]["value"]
    measured = {k: v for k, v in peers.items() if not isinstance(v, str)}
    if ours is not None and measured:
        best = max(measured, key=measured.get)
        ratio = ours / measured[best]
        cpu = {r["metric"]: r.get("cpu_rate") for r in rows}
        ours_cpu, peer_cpu = cpu.get("env_fps"), cpu.get(f"{best}_fps")
        cpu_ratio = ours_cpu / peer_cpu if ours_cpu and peer_cpu else None
        rows.append({"metric": "ratio_vs_fastest_peer", "value": ratio, "unit": "x", "peer": best,
                     "cpu_ratio": cpu_ratio, "target": TARGET_RATIO,
                     "meets_target": bool(min(ratio, cpu_ratio or ratio) >= TARGET_RATIO)})
    else:
        why = "no peer measured" if not measured else "env_fps not measured"
        rows.append(_missing_row("ratio_vs_fastest_peer", why, unit="x", target=TARGET_RATIO))
    if not quick and not isinstance(peers.get("vizdoom"), str):
        rows.append(_measure("ratio_interleaved_vizdoom", interleaved_vs_vizdoom, quick, "x"))
    for row in rows:
        row.pop("reason", None)
    return rows
