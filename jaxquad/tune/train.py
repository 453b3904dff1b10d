"""Gradient tuning: Adam (optax) on the raw gains through the whole rollout, with gradient
clipping, a guard that skips (and logs) any step whose objective or gradient is not finite,
optional backtracking, periodic validation, and checkpoints from which ``--resume`` continues
exactly. The step is :func:`tuner`, a pair of pure ``init``/``update`` functions on a
:class:`TuneState` NamedTuple (the optax shape) around any optax transformation and any gradient
estimate (:mod:`jaxquad.tune.estimators` drives it too); :func:`gradient_tune` is the loop.

Backtracking (``backtrack`` = f > 0): the objective of a closed loop that can fall into a limit
cycle jumps where a sample crosses the edge of its basin, so a step can land far above the best
iterate. An iterate worse than the best by more than ``backtrack_tolerance`` (relative) is
rejected: the next iterate is the best one plus f times the step last taken from it, and every
later step is scaled by f too (a backtracking line search along Adam's direction that costs no
extra rollouts)."""

import json
import math
import os
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from jaxquad.tune.config import TuneConfig
from jaxquad.tune.problem import Problem, Raw, value_of

CHECKPOINT = "checkpoint.npz"


def learning_rate(config: TuneConfig) -> optax.Schedule:
    """Adam's rate by step: ``warmup`` steps rising linearly from lr / (warmup + 1) to lr (so the
    first step already moves), then cosine decay to 0 at ``steps``, or constant."""
    lr, warmup = config.learning_rate, config.warmup
    start = lr / (warmup + 1)
    if config.schedule == "cosine":
        return optax.warmup_cosine_decay_schedule(start, lr, max(warmup, 1), max(config.steps, warmup + 1))
    return optax.linear_schedule(start, lr, warmup) if warmup else optax.constant_schedule(lr)


def optimizer(config: TuneConfig) -> optax.GradientTransformation:
    """Global-norm clipping, then Adam at :func:`learning_rate`."""
    return optax.chain(optax.clip_by_global_norm(config.clip_norm), optax.adam(learning_rate(config)))


def _finite(tree) -> bool:
    return bool(all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(tree)))


class TuneState(NamedTuple):
    """The tuner's state, in the optax shape (:func:`tuner`'s ``update`` maps it to the next one):
    the steps taken, the iterate, the optimiser's state, the iterate of the lowest objective so far
    and that objective, the update last taken from it, and the step scale of backtracking."""

    step: int
    raw: Raw
    opt_state: Any  # the optax transformation's state
    best: Raw
    best_value: float
    best_step: Raw
    scale: float


class Taken(NamedTuple):
    """What one ``update`` did: the objective improved on the best, the step was skipped (objective
    or gradient not finite), or the iterate was rejected (backtracking)."""

    improved: bool
    skipped: bool
    rejected: bool


class Tuner(NamedTuple):
    """A pair of pure functions: ``init(raw) -> TuneState`` and
    ``update(state, objective, gradient) -> (TuneState, Taken)``."""

    init: Callable[[Raw], TuneState]
    update: Callable[[TuneState, float, Raw], tuple[TuneState, Taken]]


def tuner(opt: optax.GradientTransformation, backtrack: float = 0.0, tolerance: float = 0.1) -> Tuner:
    """The tuner around any optax transformation ``opt``: each update takes the objective at the
    iterate and its gradient (any estimate of it), skips the step when either is not finite,
    tracks the best iterate, and with ``backtrack`` = f > 0 answers an iterate worse than the best
    by more than ``tolerance`` (relative) with the best plus f times the step last taken from it,
    every later step scaled by f too."""

    def init(raw: Raw) -> TuneState:
        return TuneState(0, raw, opt.init(raw), raw, math.inf, jax.tree.map(jnp.zeros_like, raw), 1.0)

    def update(state: TuneState, value: float, grads: Raw) -> tuple[TuneState, Taken]:
        improved = bool(np.isfinite(value) and value < state.best_value)
        skipped = not (np.isfinite(value) and _finite(grads))
        rejected = backtrack > 0 and state.step > 0 and not (value <= state.best_value * (1 + tolerance))
        best, best_value = (state.raw, value) if improved else (state.best, state.best_value)
        raw, opt_state, best_step, scale = state.raw, state.opt_state, state.best_step, state.scale
        if rejected:
            scale *= backtrack
            best_step = jax.tree.map(lambda d: backtrack * d, best_step)
            raw = optax.apply_updates(best, best_step)
        elif not skipped:
            with jax.numpy_dtype_promotion("standard"):  # optax mixes Python scalars with int32 step counts
                updates, opt_state = opt.update(grads, opt_state, raw)
                updates = jax.tree.map(lambda u: scale * u, updates)
            if improved:
                best_step = updates
            raw = optax.apply_updates(raw, updates)
        state = TuneState(state.step + 1, raw, opt_state, best, best_value, best_step, scale)
        return state, Taken(improved, skipped, rejected)

    return Tuner(init, update)


def save_checkpoint(
    out: Path, state: TuneState, history: list[dict], config_hash: str, inputs: dict[str, str] | None = None
) -> None:
    """Write the tuner's whole state, the history, the best gains so far and the digests of the
    run's ``inputs`` (by role, :mod:`jaxquad.tune.inputs`) atomically (temporary file, then rename)."""
    arrays = {f"raw/{k}": np.asarray(v) for k, v in state.raw.items()}
    arrays |= {f"best/{k}": np.asarray(v) for k, v in state.best.items()}
    arrays |= {f"best_step/{k}": np.asarray(v) for k, v in state.best_step.items()}
    arrays |= {f"opt/{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(state.opt_state))}
    meta = json.dumps({"step": state.step, "scale": state.scale, "history": history, "config_hash": config_hash,
                       "inputs": inputs or {}})  # fmt: skip
    tmp = out / (CHECKPOINT + ".tmp.npz")
    np.savez(tmp, meta=np.asarray(meta), **arrays)
    os.replace(tmp, out / CHECKPOINT)


def read_meta(path: Path) -> dict:
    """The metadata of a checkpoint (step, history, config_hash, inputs); a damaged file is a
    ``ValueError`` naming it."""
    try:
        with np.load(path) as data:
            return json.loads(str(data["meta"]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as error:
        raise ValueError(f"{str(path)!r}: damaged checkpoint ({error}); pass --overwrite to start again") from None


def load_checkpoint(
    out: Path, like: TuneState, config_hash: str, explain: Callable[[dict], str] | None = None
) -> tuple[TuneState, list[dict]]:
    """The state and history saved by :func:`save_checkpoint` (``like`` gives dtypes and
    structure); refuses a checkpoint of other inputs (``explain(meta)`` says which changed) and a
    damaged one."""
    path = out / CHECKPOINT
    meta = read_meta(path)
    if meta.get("config_hash") != config_hash:
        why = explain(meta) if explain is not None else "written by a different tune config"
        raise ValueError(f"{str(path)!r}: {why} since it was written; resume with the same inputs, or --overwrite")
    try:
        with np.load(path) as data:
            arrays = {
                name: {k: jnp.asarray(data[f"{name}/{k}"], v.dtype) for k, v in like.raw.items()}
                for name in ("raw", "best", "best_step")
            }
            leaves, treedef = jax.tree.flatten(like.opt_state)
            opt = [jnp.asarray(data[f"opt/{i}"], x.dtype) for i, x in enumerate(leaves)]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as error:
        raise ValueError(f"{str(path)!r}: damaged checkpoint ({error}); pass --overwrite to start again") from None
    opt_state = jax.tree.unflatten(treedef, opt)
    history = meta["history"]
    state = TuneState(meta["step"], arrays["raw"], opt_state, arrays["best"], _lowest(history), arrays["best_step"],
                      meta["scale"])  # fmt: skip
    return state, history


def gradient_tune(
    problem: Problem,
    config: TuneConfig,
    out: Path,
    config_hash: str,
    resume: bool = False,
    validate: Callable[[Raw], float] | None = None,
    progress: bool = True,
    inputs: dict[str, str] | None = None,
    explain: Callable[[dict], str] | None = None,
) -> tuple[Raw, float, list[dict]]:
    """Run ``config.steps`` steps of the :func:`tuner` of :func:`optimizer` (jitted) on the
    pathwise gradient; returns the raw gains of the lowest training objective seen (the
    objective of a chaotic closed loop is not monotone along the iterates), its value and the
    per-step history (objective, gradient norm, skipped, rollouts, wall time, validation
    success rate). ``inputs`` (digests by role) go into every checkpoint; ``explain(meta)`` says
    what changed when a checkpoint's hash differs."""
    opt = optimizer(config)
    steps = tuner(optax.GradientTransformation(opt.init, jax.jit(opt.update)), config.backtrack,
                  config.backtrack_tolerance)  # fmt: skip
    state, history = steps.init(problem.space.raw(problem.base)), []
    if (out / CHECKPOINT).exists():
        if not resume:
            raise ValueError(f"{out / CHECKPOINT} exists: pass --resume to continue it, or choose another --out")
        state, history = load_checkpoint(out, state, config_hash, explain)
    n = problem.n_samples
    bar = tqdm(range(state.step, config.steps), initial=state.step, total=config.steps, desc="gradient",
               disable=not progress)  # fmt: skip
    for step in bar:
        t0 = time.perf_counter()
        (value, metrics), grads = problem.value_and_grad(state.raw, problem.params)
        value = float(value)
        state, taken = steps.update(state, value, grads)
        grad_norm = float(optax.tree.norm(grads)) if not taken.skipped else float("nan")
        row = {
            "step": step, "objective": value, "grad_norm": grad_norm, "skipped": taken.skipped,
            "rejected": taken.rejected, "scale": state.scale,
            "train_success": float(np.mean(np.asarray(metrics.success))),
            "rollouts": (history[-1]["rollouts"] if history else 0) + n,
            "wall_s": (history[-1]["wall_s"] if history else 0.0) + time.perf_counter() - t0,
        }  # fmt: skip
        if taken.skipped:
            tqdm.write(f"step {step}: objective or gradient not finite, update skipped")
        if validate is not None and ((step + 1) % config.validate_every == 0 or step + 1 == config.steps):
            row["validation_success"] = validate(state.raw)
        history.append(row)
        bar.set_postfix(objective=f"{value:.4g}", grad=f"{grad_norm:.3g}", success=f"{row['train_success']:.2f}")
        if (step + 1) % config.checkpoint_every == 0 or step + 1 == config.steps:
            save_checkpoint(out, state, history, config_hash, inputs)
    final = value_of(problem, state.raw)
    if np.isfinite(final) and final < state.best_value:
        return state.raw, final, history
    return state.best, state.best_value, history


def _lowest(history: list[dict]) -> float:
    """The lowest finite objective of the history (inf when there is none)."""
    return min([h["objective"] for h in history if np.isfinite(h["objective"])], default=np.inf)
