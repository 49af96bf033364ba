"""D4PG's K parallel actors: actor loops away from the learner, handing 1-step transitions back in chunks.

:class:`ActorPool` runs ``num_actors`` copies of one actor loop (:class:`ActorLoop`), each with its own
vector env and its own copy of the actor net, and returns what they collected as :class:`Chunk` s. The same
loop runs on one of two engines:

- ``"process"``: ``multiprocessing`` *spawn* processes (fork is unsafe once torch has started threads).
  Weights go through one shared-memory block guarded by a sequence counter (a seqlock: the learner is the
  only writer; an actor copies between chunks and retries if the counter moved), so publishing never
  blocks and the newest version always wins. Transitions come back on one pipe per actor, and each actor
  holds a few credits (a semaphore: ``queue_chunks`` chunks in flight over all actors): it blocks when
  they are spent, so the learner's update rate limits collection (back-pressure). One pipe per actor, not
  one shared queue, so an actor killed in the middle of a message corrupts only its own channel.
- ``"ray"``: the same class as a Ray actor; one ``run_chunk`` call in flight per actor, weights handed to
  the next call with ``ray.put`` (``pip install 'rlkit[ray]'``).

Liveness: every :meth:`ActorPool.collect` notices a dead actor and restarts it (a new seed from
``(seed, actor, restart)``) up to ``max_restarts`` times; an actor whose Python code raised (the student's
``noisy_action``, a NaN action) sends its traceback and the learner raises it, without restarting (it would
raise again); nothing arriving within ``timeout_s`` is a ``TimeoutError``. The learner never waits forever.

With the process engine a *script* that makes a pool needs the usual ``if __name__ == "__main__":`` guard
(spawned children import the main module); notebooks need nothing.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import signal
import socket
import sys
import sysconfig
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

import cloudpickle
import numpy as np
import torch

from rlkit.offpolicy.loop import checked_actions
from rlkit.run import finished_episodes

__all__ = ["ActorLoop", "ActorPool", "ActorSpec", "Chunk", "actor_seed", "measure_collection"]

ENGINES = ("process", "ray")
RAY_HINT = "pip install 'rlkit[ray]' (or ray==2.61.0)"
_RAISED_EXIT = 3  # exit code of an actor process that sent its traceback (a Python exception, not a crash)


@dataclass
class ActorSpec:
    """Everything an actor needs to run on its own (picklable): the env, the net's spec, the exploration."""

    env_id: str  # a Gymnasium id or "dmc:<domain>-<task>" (rlkit.envs.make_vec_env)
    env_kwargs: dict[str, Any]  # passed to make_vec_env (e.g. max_episode_steps)
    envs_per_actor: int  # sub-envs each actor steps together
    actor_net_spec: dict[str, Any]  # DeterministicActor(...).spec: each actor builds its own copy
    exploration_noise: float  # sigma passed to noisy_action
    low: np.ndarray  # action bounds (float32, shape (act_dim,))
    high: np.ndarray
    noisy_action: Callable[..., Any]  # the student's noisy_action(mu, sigma, low, high), shipped with cloudpickle
    steps_per_chunk: int = 50  # vector steps per message (T of a Chunk)


@dataclass
class Chunk:
    """One actor's ``T`` consecutive vector-env steps (``E`` sub-envs), all numpy, with the true next obs."""

    actor: int  # which actor collected it
    obs: np.ndarray  # (T, E, obs_dim) float32
    action: np.ndarray  # (T, E, act_dim) float32, inside the bounds
    reward: np.ndarray  # (T, E) float32
    next_obs: np.ndarray  # (T, E, obs_dim) float32: infos["final_obs"] where an episode ended (as loop.py does)
    terminated: np.ndarray  # (T, E) bool
    truncated: np.ndarray  # (T, E) bool
    episodes: list[tuple[float, int]]  # (return, length) of the episodes that finished in this chunk
    version: int  # the weights version every action of the chunk came from (0: nothing published yet)


@dataclass
class _Weights:
    """A published version: flat float32 parameters (state-dict order), normalizer mean/var, random flag."""

    version: int
    flat: np.ndarray | None  # None: keep the parameters the actor has
    obs_mean_var: tuple[np.ndarray, np.ndarray] | None
    random: bool


def actor_seed(seed: int, actor: int, restart: int) -> int:
    """The seed of one actor's run: derived from ``(seed, actor, restart)`` so no two runs share a stream."""
    return int(np.random.SeedSequence([int(seed), int(actor), int(restart)]).generate_state(1)[0])


def _by_value_module(fn: Any) -> Any | None:
    """The module to pickle ``fn`` by value with (a loose script or test file an actor may not import), or None."""
    name = getattr(fn, "__module__", None)
    module = sys.modules.get(name) if name else None
    if module is None or name == "__main__" or name.split(".")[0] == "rlkit":
        return None  # __main__ (a notebook) is pickled by value already; rlkit imports everywhere
    path = os.path.abspath(getattr(module, "__file__", None) or "")
    installed = [sysconfig.get_paths()[k] for k in ("stdlib", "purelib", "platlib")]
    if not path or any(path.startswith(os.path.abspath(p)) for p in installed):
        return None
    return module


def _dumps_spec(spec: ActorSpec) -> bytes:
    """``spec`` as cloudpickle bytes, the student's function by value unless it lives in an installed package."""
    module = _by_value_module(spec.noisy_action)
    if module is None:
        return cloudpickle.dumps(spec)
    cloudpickle.register_pickle_by_value(module)
    try:
        return cloudpickle.dumps(spec)
    finally:
        cloudpickle.unregister_pickle_by_value(module)


class ActorLoop:
    """One actor: its vector env and net, acting ``noisy_action(mu(normalized obs))``; the code both engines run.

    Construction never raises: an error (a bad env id, a spec that does not unpickle) is kept and returned by
    :meth:`run_chunk` as ``("error", traceback)``, so the learner raises it instead of restarting the actor.
    """

    def __init__(self, spec_bytes: bytes, actor: int, seed: int) -> None:
        self.actor, self.version, self.random = int(actor), 0, True  # until the first publish: uniform actions
        self.error: str | None = None
        try:
            self._build(spec_bytes, seed)
        except Exception:
            self.error = traceback.format_exc()

    def _build(self, spec_bytes: bytes, seed: int) -> None:
        from rlkit.envs import make_vec_env
        from rlkit.nets import build_from_spec
        from rlkit.normalizer import RunningMeanStd

        torch.set_num_threads(1)  # K actors and a learner share the cores: one thread each
        self.spec: ActorSpec = cloudpickle.loads(spec_bytes)
        spec = self.spec
        torch.manual_seed(seed)  # the noise of torch.randn_like in noisy_action
        self.rng = np.random.default_rng(seed)  # the warm-up's uniform actions
        self.envs = make_vec_env(spec.env_id, spec.envs_per_actor, seed=seed, **spec.env_kwargs)
        self.obs, _ = self.envs.reset(seed=[seed + i for i in range(spec.envs_per_actor)])
        self.net = build_from_spec(spec.actor_net_spec)
        self.net.requires_grad_(False)
        self.rms = RunningMeanStd(self.net.spec["obs_dim"])
        self.normalize = False
        self.low = np.asarray(spec.low, np.float32).reshape(-1)
        self.high = np.asarray(spec.high, np.float32).reshape(-1)
        self.low_t, self.high_t = torch.as_tensor(self.low), torch.as_tensor(self.high)  # as DDPGAgent.act passes

    def set_weights(self, weights: _Weights | None) -> None:
        """Take a published version (None: keep the current one): parameters, normalizer statistics, mode."""
        if weights is None or weights.version == self.version or self.error is not None:
            return
        if weights.flat is not None:
            flat = torch.as_tensor(np.asarray(weights.flat, dtype=np.float32))
            state, offset = {}, 0
            for key, ref in self.net.state_dict().items():
                state[key] = flat[offset:offset + ref.numel()].view_as(ref)
                offset += ref.numel()
            self.net.load_state_dict(state)
        self.normalize = weights.obs_mean_var is not None
        if weights.obs_mean_var is not None:
            self.rms.mean = np.asarray(weights.obs_mean_var[0], np.float64)
            self.rms.var = np.asarray(weights.obs_mean_var[1], np.float64)
        self.version, self.random = int(weights.version), bool(weights.random)

    def _act(self, obs: np.ndarray) -> np.ndarray:
        """One action per sub-env, checked against the bounds: uniform (warm-up) or noisy_action(mu(s))."""
        spec, num_envs = self.spec, self.spec.envs_per_actor
        if self.random:
            action = self.rng.uniform(self.low, self.high, size=(num_envs, self.low.size))
        else:
            x = self.rms.normalize(obs) if self.normalize else obs
            with torch.inference_mode():
                out = spec.noisy_action(self.net(torch.as_tensor(x, dtype=torch.float32)), spec.exploration_noise,
                                        self.low_t, self.high_t)
                action = out.detach().cpu().numpy() if isinstance(out, torch.Tensor) else np.asarray(out)
        return checked_actions(np.asarray(action, dtype=np.float32), self.low, self.high, num_envs)

    def chunk(self) -> Chunk:
        """``steps_per_chunk`` vector steps with the current weights (raises what the actor's code raises)."""
        steps, num_envs = self.spec.steps_per_chunk, self.spec.envs_per_actor
        obs_dim, act_dim = int(np.prod(self.obs.shape[1:])), self.low.size
        out = Chunk(self.actor, np.empty((steps, num_envs, obs_dim), np.float32),
                    np.empty((steps, num_envs, act_dim), np.float32), np.empty((steps, num_envs), np.float32),
                    np.empty((steps, num_envs, obs_dim), np.float32), np.empty((steps, num_envs), bool),
                    np.empty((steps, num_envs), bool), [], self.version)
        for t in range(steps):
            obs = self.obs
            action = self._act(obs)
            next_obs, reward, terminated, truncated, infos = self.envs.step(action)
            real_next = np.array(next_obs, dtype=np.float32, copy=True)
            if "final_obs" in infos:  # same-step autoreset: next_obs is already the reset obs where an episode ended
                ended = np.asarray(infos.get("_final_obs", terminated | truncated), dtype=bool)
                for i in np.flatnonzero(ended):
                    real_next[i] = infos["final_obs"][i]  # s_{t+1}: the true last observation of the episode
            out.obs[t], out.action[t], out.reward[t], out.next_obs[t] = obs, action, reward, real_next
            out.terminated[t], out.truncated[t] = terminated, truncated
            out.episodes += finished_episodes(infos)
            self.obs = next_obs
        return out

    def run_chunk(self, weights: _Weights | None = None) -> tuple[str, Any]:
        """Take ``weights`` (if newer), collect one chunk: ``("chunk", Chunk)`` or ``("error", traceback)``."""
        if self.error is not None:
            return "error", self.error
        try:
            self.set_weights(weights)
            return "chunk", self.chunk()
        except Exception:
            self.error = traceback.format_exc()
            return "error", self.error


# ------------------------------------------------------------------ process engine


class _SharedWeights:
    """One shared-memory block of weights for all actor processes: a seqlock the learner alone writes."""

    def __init__(self, ctx: Any, num_params: int, obs_dim: int) -> None:
        self.meta = ctx.RawArray("q", 5)  # [sequence (odd while writing), version, random, has stats, has params]
        self.meta[2] = 1  # version 0: uniform random actions until the first publish
        self.params = ctx.RawArray("f", max(num_params, 1))
        self.stats = ctx.RawArray("d", 2 * obs_dim)
        self.obs_dim = obs_dim

    def write(self, w: _Weights) -> None:
        """Publish ``w`` (learner side; never blocks)."""
        self.meta[0] += 1  # odd: a write is in progress
        if w.flat is not None:
            np.frombuffer(self.params, dtype=np.float32)[: w.flat.size] = w.flat
            self.meta[4] = 1
        if w.obs_mean_var is not None:
            stats = np.frombuffer(self.stats, dtype=np.float64)
            stats[: self.obs_dim], stats[self.obs_dim:] = w.obs_mean_var
        self.meta[1], self.meta[2], self.meta[3] = w.version, int(w.random), int(w.obs_mean_var is not None)
        self.meta[0] += 1  # even: consistent again

    def read(self, have: int) -> _Weights | None:
        """The newest version if it is not ``have`` (actor side; None while a write is in progress)."""
        for _ in range(50):
            seq = self.meta[0]
            if seq % 2:
                time.sleep(1e-4)
                continue
            version = int(self.meta[1])
            if version == have:
                return None
            flat = np.array(np.frombuffer(self.params, dtype=np.float32))
            stats = np.array(np.frombuffer(self.stats, dtype=np.float64))
            random, has_stats, has_params = bool(self.meta[2]), bool(self.meta[3]), bool(self.meta[4])
            if self.meta[0] == seq:
                mean_var = (stats[: self.obs_dim], stats[self.obs_dim:]) if has_stats else None
                return _Weights(version, flat if has_params else None, mean_var, random)
        return None  # the learner is writing fast; the next chunk takes the version


def _process_main(spec_bytes: bytes, actor: int, seed: int, conn: Connection, credits: Any,
                  shared: _SharedWeights) -> None:
    """An actor process: chunks with the newest shared weights, each sent once it holds a credit."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C in a notebook stops the learner, which closes the pool
    parent = os.getppid()
    loop = ActorLoop(spec_bytes, actor, seed)
    while True:
        kind, payload = loop.run_chunk(shared.read(loop.version))
        if kind == "error":
            conn.send((kind, payload))
            conn.close()
            sys.exit(_RAISED_EXIT)
        while not credits.acquire(timeout=1.0):  # back-pressure: wait while the learner has not taken enough
            if os.getppid() != parent:
                return  # the learner is gone (killed): no orphan keeps a core busy
        conn.send((kind, payload))


@dataclass
class _ProcessSlot:
    """One actor process and its channel: the pipe it writes chunks to, its credits, its generation."""

    process: Any
    conn: Connection
    credits: Any
    received: int = 0


# ------------------------------------------------------------------ ray engine


def _import_ray() -> Any:
    """``ray``, or an ImportError saying how to install it."""
    try:
        import ray
    except ImportError as err:
        raise ImportError(f"engine='ray' needs Ray, which is not installed: {RAY_HINT}") from err
    return ray


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of ``"host:port"`` or ``"ray://host:port"``; None for ``"auto"`` and other forms."""
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host or "127.0.0.1", int(port)


def _no_cluster(address: str) -> str:
    return (f"could not reach a Ray cluster at {address!r}: run `ray start --head` on that machine (and check "
            "the host and port it prints), or omit --address / pass address=None for a local cluster")


def _probe(address: str, timeout_s: float = 5.0) -> None:
    """A ConnectionError naming ``address`` when nothing listens there (Ray's own connect retries for minutes)."""
    hp = _host_port(address)
    if hp is None:
        return
    try:
        socket.create_connection(hp, timeout=timeout_s).close()
    except OSError as err:
        raise ConnectionError(f"{_no_cluster(address)} ({err})") from None


def _connect_ray(ray: Any, address: str, timeout_s: float = 15.0) -> None:
    """``ray.init(address=...)`` or a ConnectionError naming the address and the fix within ~``timeout_s``
    (in a daemon thread: an address that accepts the socket but is no Ray head never completes the handshake)."""
    fix = _no_cluster(address)
    errors: list[BaseException] = []

    def init() -> None:
        try:
            ray.init(address=address, log_to_driver=False, logging_level="ERROR")
        except BaseException as err:
            errors.append(err)

    thread = threading.Thread(target=init, daemon=True, name="rlkit-ray-connect")
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        raise ConnectionError(f"{fix} (the address answers but no Ray handshake within {timeout_s:g} s)")
    if errors:
        raise ConnectionError(f"{fix} ({type(errors[0]).__name__}: {errors[0]})") from errors[0]


# ------------------------------------------------------------------ the pool


class ActorPool:
    """K actor loops on separate processes (or Ray actors), their 1-step transitions handed back as Chunks.

    ``publish`` sends new weights to every actor; ``collect`` returns the chunks that have arrived and keeps
    the actors alive (restarts, errors, timeouts: see the module docstring); ``close`` stops everything.
    """

    def __init__(self, spec: ActorSpec, num_actors: int, seed: int, engine: str = "process",
                 address: str | None = None, max_restarts: int = 3, queue_chunks: int = 8,
                 timeout_s: float = 60.0) -> None:
        from rlkit.nets import build_from_spec

        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        if num_actors < 1 or spec.envs_per_actor < 1 or spec.steps_per_chunk < 1:
            raise ValueError(f"num_actors={num_actors}, envs_per_actor={spec.envs_per_actor} and steps_per_chunk="
                             f"{spec.steps_per_chunk} must all be at least 1")
        if address is not None and engine != "ray":
            raise ValueError(f"address={address!r} is for engine='ray' (the process engine runs on this machine)")
        template = build_from_spec(spec.actor_net_spec)
        self._shapes = {k: tuple(v.shape) for k, v in template.state_dict().items()}
        self._num_params = sum(math.prod(s) for s in self._shapes.values())
        self._obs_dim = int(spec.actor_net_spec["obs_dim"])
        act_dim = int(spec.actor_net_spec["act_dim"])
        if np.shape(spec.low) != (act_dim,) or np.shape(spec.high) != (act_dim,):
            raise ValueError(f"low {np.shape(spec.low)} and high {np.shape(spec.high)} must have the actor's act_dim "
                             f"({act_dim},)")
        self.spec, self.num_actors, self.seed, self.engine = spec, int(num_actors), int(seed), engine
        self.max_restarts, self.timeout_s = int(max_restarts), float(timeout_s)
        self.restarts: dict[int, int] = dict.fromkeys(range(self.num_actors), 0)
        self.steps_collected = 0
        self._restarted: list[int] = []
        self._spec_bytes = _dumps_spec(spec)
        self._version = 0
        self._latest = _Weights(0, None, None, True)
        self._closed = False
        self._fatal: BaseException | None = None  # an actor's error: raised again by every later collect
        self._last_arrival = time.monotonic()
        self._credits = max(1, math.ceil(queue_chunks / self.num_actors))  # chunks in flight per actor
        self._slots: dict[int, _ProcessSlot] = {}
        self._ray: Any = None
        self._owns_ray = False
        try:
            if engine == "process":
                self._ctx = mp.get_context("spawn")
                self._shared = _SharedWeights(self._ctx, self._num_params, self._obs_dim)
                for i in range(self.num_actors):
                    self._start_process(i)
            else:
                self._start_ray(address)
        except BaseException:
            self.close()
            raise

    # -------------------------------------------------------------- public API

    def publish(self, actor_state_dict: dict[str, Any] | None, obs_mean_var: tuple[np.ndarray, np.ndarray] | None,
                random: bool) -> None:
        """New weights (and normalizer mean/var, or None) for every actor, as the next version; ``random``: the
        actors take uniform actions in the bounds (warm-up). Never blocks: actors pick it up between chunks."""
        self._check_open()
        flat = None if actor_state_dict is None else self._flatten(actor_state_dict)
        if obs_mean_var is not None:
            mean, var = (np.asarray(x, dtype=np.float64).reshape(-1) for x in obs_mean_var)
            if mean.shape != (self._obs_dim,) or var.shape != (self._obs_dim,):
                raise ValueError(f"obs_mean_var must be two arrays of shape ({self._obs_dim},), got {mean.shape} "
                                 f"and {var.shape}")
            obs_mean_var = (mean, var)
        if flat is None and self._latest.flat is not None:
            flat = self._latest.flat  # a restarted actor must still get the last weights
        self._version += 1
        self._latest = _Weights(self._version, flat, obs_mean_var, bool(random))
        if self.engine == "process":
            self._shared.write(self._latest)
        else:
            self._weights_ref = self._ray.put(self._latest)

    def collect(self, max_wait_s: float | None = None) -> list[Chunk]:
        """Every chunk that has arrived, waiting up to ``max_wait_s`` (None: ``timeout_s``) for at least one.

        Restarts dead actors (see :meth:`restarted_since_last_collect`; the chunks a dead actor sent that
        arrive in the same call are dropped, so its new run starts clean); raises RuntimeError for an actor
        that raised or died too often, TimeoutError when nothing arrived for ``timeout_s``.
        """
        self._check_open()
        if self._fatal is not None:
            raise self._fatal
        self._restarted = []
        wait_s = self.timeout_s if max_wait_s is None else max(0.0, float(max_wait_s))
        try:
            got: list[tuple[int, Chunk]] = (self._collect_process(wait_s) if self.engine == "process"
                                            else self._collect_ray(wait_s))
        except RuntimeError as err:
            self._fatal = err
            raise
        chunks = [c for gen, c in got if gen == self.restarts[c.actor]]
        if chunks:
            self._last_arrival = time.monotonic()
        elif time.monotonic() - self._last_arrival >= self.timeout_s:
            alive = ", ".join(str(i) for i in range(self.num_actors))
            raise TimeoutError(f"no chunk arrived from actors {alive} for {self.timeout_s:g} s although they are "
                               "alive: an env step or the actor net is hanging, or the machine is overloaded "
                               "(fewer actors, or raise timeout_s)")
        self.steps_collected += sum(c.reward.size for c in chunks)
        return chunks

    def restarted_since_last_collect(self) -> list[int]:
        """Ids of the actors the last :meth:`collect` restarted (the learner resets their n-step windows)."""
        return list(self._restarted)

    def pids(self) -> dict[int, int | None]:
        """Actor id -> OS process id of its current run (process engine; None on Ray), e.g. to watch or kill it."""
        if self.engine != "process":
            return dict.fromkeys(range(self.num_actors))
        return {i: slot.process.pid for i, slot in self._slots.items()}

    def close(self) -> None:
        """Stop every actor and release the channels (and a local Ray this pool started); idempotent."""
        if self._closed:
            return
        self._closed = True
        for i in list(self._slots):
            self._stop_process(i)
        if self._ray is not None:
            for handle in getattr(self, "_handles", {}).values():
                with contextlib.suppress(Exception):
                    self._ray.kill(handle)
            if self._owns_ray:
                with contextlib.suppress(Exception):
                    self._ray.shutdown()

    def __enter__(self) -> ActorPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # -------------------------------------------------------------- shared helpers

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this ActorPool is closed; make a new one")

    def _flatten(self, state: dict[str, Any]) -> np.ndarray:
        """The state dict as one float32 vector in the template's key order, or a clear error."""
        missing, extra = set(self._shapes) - set(state), set(state) - set(self._shapes)
        if missing or extra:
            raise ValueError(f"publish: the state dict does not match actor_net_spec: missing {sorted(missing)}, "
                             f"unexpected {sorted(extra)}")
        parts = []
        for key, shape in self._shapes.items():
            value = state[key]
            arr = (value.detach().to("cpu", torch.float32).numpy() if isinstance(value, torch.Tensor)
                   else np.asarray(value, np.float32))
            if arr.shape != shape:
                raise ValueError(f"publish: {key} has shape {arr.shape}, actor_net_spec expects {shape}")
            parts.append(arr.reshape(-1))
        return np.concatenate(parts).astype(np.float32, copy=False) if parts else np.zeros(0, np.float32)

    def _raised(self, actor: int, text: str) -> RuntimeError:
        return RuntimeError(f"actor {actor} raised an exception (its code runs noisy_action, the actor net and "
                            f"the env; not restarted, it would raise again):\n{text}")

    def _died(self, actor: int, why: str) -> None:
        """Count a death of ``actor``: restart it, or raise once it has used its ``max_restarts``."""
        if self.restarts[actor] >= self.max_restarts:
            raise RuntimeError(f"actor {actor} died ({why}) after {self.restarts[actor]} restarts "
                               f"(max_restarts={self.max_restarts}); giving up")
        self.restarts[actor] += 1
        self._restarted.append(actor)
        self._last_arrival = time.monotonic()  # the new actor needs its start-up time
        if self.engine == "process":
            self._start_process(actor)
        else:
            self._start_ray_actor(actor)

    # -------------------------------------------------------------- process engine

    def _start_process(self, i: int) -> None:
        reader, writer = self._ctx.Pipe(duplex=False)
        credits = self._ctx.Semaphore(self._credits)
        seed = actor_seed(self.seed, i, self.restarts[i])
        process = self._ctx.Process(target=_process_main, name=f"rlkit-actor-{i}", daemon=True,
                                    args=(self._spec_bytes, i, seed, writer, credits, self._shared))
        process.start()
        writer.close()  # only the child holds the write end: its death reads as EOF here, never a hang
        self._slots[i] = _ProcessSlot(process, reader, credits)

    def _stop_process(self, i: int) -> None:
        slot = self._slots.pop(i, None)
        if slot is None:
            return
        if slot.process.is_alive():
            slot.process.terminate()
        slot.process.join(2.0)
        if slot.process.is_alive():
            slot.process.kill()
            slot.process.join(2.0)
        with contextlib.suppress(Exception):
            slot.conn.close()
        with contextlib.suppress(Exception):
            slot.process.close()

    def _drain(self, i: int, out: list[tuple[int, Chunk]]) -> bool:
        """Read every message actor ``i`` has sent into ``out``; False when its channel is closed or broken."""
        slot, gen = self._slots[i], self.restarts[i]
        while True:
            try:
                if not slot.conn.poll():
                    return True
                kind, payload = slot.conn.recv()
            except (EOFError, OSError):
                return False
            except Exception:  # a message cut off by a kill
                return False
            if kind == "error":
                raise self._raised(i, payload)
            slot.credits.release()
            slot.received += 1
            out.append((gen, payload))

    def _check_process(self, i: int, out: list[tuple[int, Chunk]]) -> None:
        """Drain actor ``i``; if it is dead (or its channel broke), restart it or raise."""
        slot = self._slots[i]
        ok = self._drain(i, out)
        if ok and slot.process.is_alive():
            return
        slot.process.join(1.0)
        code = slot.process.exitcode
        if code is None:  # the channel broke but the process lives on: stop it and treat it as dead
            slot.process.kill()
            slot.process.join(2.0)
            code = slot.process.exitcode
        if code == _RAISED_EXIT:
            raise RuntimeError(f"actor {i} exited after an exception whose traceback did not reach the learner")
        why = f"exit code {code}"
        if code is not None and code < 0:
            with contextlib.suppress(ValueError):
                why += f", {signal.Signals(-code).name}"
                if -code == signal.SIGKILL:
                    why += ": killed (os.kill, or the out-of-memory killer)"
        self._stop_process(i)
        self._died(i, why)

    def _collect_process(self, wait_s: float) -> list[tuple[int, Chunk]]:
        out: list[tuple[int, Chunk]] = []
        deadline = time.monotonic() + wait_s
        while True:
            for i in range(self.num_actors):
                self._check_process(i, out)
            remaining = deadline - time.monotonic()
            if out or remaining <= 0:
                return out
            objs: list[Any] = [s.conn for s in self._slots.values()]
            objs += [s.process.sentinel for s in self._slots.values()]
            wait(objs, timeout=min(remaining, 1.0))

    # -------------------------------------------------------------- ray engine

    def _start_ray(self, address: str | None) -> None:
        ray = self._ray = _import_ray()
        if address is not None:
            _probe(address)  # a dead address is a ConnectionError first, whatever state Ray is in
            if ray.is_initialized():
                raise RuntimeError(f"Ray is already initialized in this process; call ray.shutdown() before "
                                   f"connecting to {address!r}, or pass address=None to use that connection")
            _connect_ray(ray, address)
            self._owns_ray = True
        elif not ray.is_initialized():
            ray.init(num_cpus=max(os.cpu_count() or 1, self.num_actors), include_dashboard=False,
                     log_to_driver=False, logging_level="ERROR", configure_logging=True)
            self._owns_ray = True
        cpus = float(ray.cluster_resources().get("CPU", 1.0))
        self._ray_cls = ray.remote(num_cpus=min(1.0, cpus / self.num_actors), max_restarts=0)(ActorLoop)
        self._weights_ref = ray.put(self._latest)
        self._handles: dict[int, Any] = {}
        self._futures: dict[int, Any] = {}  # actor -> its run_chunk in flight
        self._handed: dict[int, int] = {}  # actor -> the version last handed to it
        for i in range(self.num_actors):
            self._start_ray_actor(i)

    def _start_ray_actor(self, i: int) -> None:
        old = self._handles.pop(i, None)
        if old is not None:
            with contextlib.suppress(Exception):
                self._ray.kill(old)
        self._handles[i] = self._ray_cls.remote(self._spec_bytes, i, actor_seed(self.seed, i, self.restarts[i]))
        self._handed[i] = -1
        self._submit(i)

    def _submit(self, i: int) -> None:
        """Keep one run_chunk of actor ``i`` in flight, with the newest weights if it has not had them."""
        fresh = self._handed[i] != self._latest.version
        self._handed[i] = self._latest.version
        self._futures[i] = self._handles[i].run_chunk.remote(self._weights_ref if fresh else None)

    def _collect_ray(self, wait_s: float) -> list[tuple[int, Chunk]]:
        ray = self._ray
        out: list[tuple[int, Chunk]] = []
        deadline = time.monotonic() + wait_s
        while True:
            by_ref = {f: i for i, f in self._futures.items()}
            remaining = max(0.0, deadline - time.monotonic())
            ready, _ = ray.wait(list(by_ref), num_returns=1, timeout=min(remaining, 1.0))
            if ready:  # and every other one that is done by now
                ready, _ = ray.wait(list(by_ref), num_returns=len(by_ref), timeout=0)
            for ref in ready:
                i = by_ref[ref]
                gen = self.restarts[i]
                try:
                    kind, payload = ray.get(ref)
                except ray.exceptions.RayActorError as err:  # died or unreachable: restart it
                    self._died(i, f"{type(err).__name__}: {err}")
                    continue
                except ray.exceptions.RayError as err:
                    raise self._raised(i, str(err)) from err
                if kind == "error":
                    raise self._raised(i, payload)
                out.append((gen, payload))
                self._submit(i)
            if out or deadline - time.monotonic() <= 0:
                return out


# ------------------------------------------------------------------ measurement


def measure_collection(spec: ActorSpec, actor_counts: Sequence[int] = (1, 2, 3), seconds: float = 5.0,
                       engine: str = "process", seed: int = 0) -> list[tuple[int, float]]:
    """Rows ``(actors, env steps per second)``: collection alone (no learner) with each number of actors,
    the policy acting (not the warm-up), start-up excluded, to see where collection saturates the cores."""
    from rlkit.nets import build_from_spec

    state = build_from_spec(spec.actor_net_spec).state_dict()
    rows = []
    for n in actor_counts:
        with ActorPool(spec, n, seed, engine=engine) as pool:
            pool.publish(state, None, random=False)
            seen: set[int] = set()
            while len(seen) < n:  # every actor started and acting with the published weights
                seen |= {c.actor for c in pool.collect() if c.version == 1}
            start, steps = time.perf_counter(), 0
            while (elapsed := time.perf_counter() - start) < seconds:
                steps += sum(c.reward.size for c in pool.collect(max_wait_s=max(0.0, seconds - elapsed)))
            rows.append((int(n), steps / max(time.perf_counter() - start, 1e-9)))
    return rows

