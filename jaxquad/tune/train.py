"""Gradient tuning: Adam (optax) on the raw gains through the whole rollout, with gradient
clipping, a guard that skips (and logs) any step whose objective or gradient is not finite,
optional backtracking, periodic validation, and checkpoints from which ``--resume`` continues
exactly.

Backtracking (``backtrack`` = f > 0): the objective of a closed loop that can fall into a limit
cycle jumps where a sample crosses the edge of its basin, so a step can land far above the best
iterate. An iterate worse than the best by more than ``backtrack_tolerance`` (relative) is
rejected: the next iterate is the best one plus f times the step last taken from it, and every
later step is scaled by f too (a backtracking line search along Adam's direction that costs no
extra rollouts)."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from jaxquad.tune.config import TuneConfig
from jaxquad.tune.problem import Problem, Raw

CHECKPOINT = "checkpoint.npz"


def optimizer(config: TuneConfig) -> optax.GradientTransformation:
    """Global-norm clipping, then Adam with a (warmup +) cosine or constant learning rate."""
    if config.schedule == "cosine":
        rate = optax.warmup_cosine_decay_schedule(
            0.0 if config.warmup else config.learning_rate, config.learning_rate,
            max(config.warmup, 1), max(config.steps, config.warmup + 1),
        )  # fmt: skip
    else:
        rate = (
            optax.linear_schedule(0.0, config.learning_rate, config.warmup) if config.warmup else config.learning_rate
        )
    return optax.chain(optax.clip_by_global_norm(config.clip_norm), optax.adam(rate))


def _finite(tree) -> bool:
    return bool(all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(tree)))


@dataclasses.dataclass
class _State:
    """Everything a resumed run needs: the iterate, Adam's state, the best iterate, the step
    last taken from it, the step scale of backtracking and the history."""

    step: int
    raw: Raw
    opt_state: Any
    best: Raw
    best_step: Raw
    scale: float
    history: list[dict]


def save_checkpoint(out: Path, state: _State, config_hash: str) -> None:
    """Write the optimiser's whole state and the best gains so far atomically (temporary file,
    then rename)."""
    arrays = {f"raw/{k}": np.asarray(v) for k, v in state.raw.items()}
    arrays |= {f"best/{k}": np.asarray(v) for k, v in state.best.items()}
    arrays |= {f"best_step/{k}": np.asarray(v) for k, v in state.best_step.items()}
    arrays |= {f"opt/{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(state.opt_state))}
    meta = json.dumps({"step": state.step, "scale": state.scale, "history": state.history, "config_hash": config_hash})
    tmp = out / (CHECKPOINT + ".tmp.npz")
    np.savez(tmp, meta=np.asarray(meta), **arrays)
    os.replace(tmp, out / CHECKPOINT)


def load_checkpoint(out: Path, like: _State, config_hash: str) -> _State:
    """The state saved by :func:`save_checkpoint` (``like`` gives dtypes and structure);
    refuses a checkpoint of another config."""
    with np.load(out / CHECKPOINT) as data:
        meta = json.loads(str(data["meta"]))
        if meta["config_hash"] != config_hash:
            raise ValueError(f"{out / CHECKPOINT}: written by a different tune config; use another --out")
        arrays = {
            name: {k: jnp.asarray(data[f"{name}/{k}"], v.dtype) for k, v in like.raw.items()}
            for name in ("raw", "best", "best_step")
        }
        leaves, treedef = jax.tree.flatten(like.opt_state)
        opt_state = jax.tree.unflatten(treedef, [jnp.asarray(data[f"opt/{i}"], x.dtype) for i, x in enumerate(leaves)])
    return _State(meta["step"], arrays["raw"], opt_state, arrays["best"], arrays["best_step"], meta["scale"],
                  meta["history"])  # fmt: skip


def gradient_tune(
    problem: Problem,
    config: TuneConfig,
    out: Path,
    config_hash: str,
    resume: bool = False,
    validate: Callable[[Raw], float] | None = None,
    progress: bool = True,
) -> tuple[Raw, float, list[dict]]:
    """Run ``config.steps`` Adam steps; returns the raw gains of the lowest training objective
    seen (the objective of a chaotic closed loop is not monotone along the iterates), its value
    and the per-step history (objective, gradient norm, skipped, rollouts, wall time,
    validation success rate)."""
    opt = optimizer(config)
    raw = problem.space.raw(problem.base)
    state = _State(0, raw, opt.init(raw), raw, jax.tree.map(jnp.zeros_like, raw), 1.0, [])
    if (out / CHECKPOINT).exists():
        if not resume:
            raise ValueError(f"{out / CHECKPOINT} exists: pass --resume to continue it, or choose another --out")
        state = load_checkpoint(out, state, config_hash)
    update = jax.jit(opt.update)
    n = problem.n_samples
    bar = tqdm(range(state.step, config.steps), initial=state.step, total=config.steps, desc="gradient",
               disable=not progress)  # fmt: skip
    for step in bar:
        t0 = time.perf_counter()
        (value, metrics), grads = problem.value_and_grad(state.raw, problem.params)
        value = float(value)
        lowest = _lowest(state.history)
        improved = np.isfinite(value) and value < lowest
        skipped = not (np.isfinite(value) and _finite(grads))
        rejected = config.backtrack > 0 and step > 0 and not (value <= lowest * (1 + config.backtrack_tolerance))
        grad_norm = float(optax.tree.norm(grads)) if not skipped else float("nan")
        if improved:
            state.best = state.raw
        if rejected:
            state.scale *= config.backtrack
            state.best_step = jax.tree.map(lambda d: config.backtrack * d, state.best_step)
            state.raw = optax.apply_updates(state.best, state.best_step)
        elif not skipped:
            with jax.numpy_dtype_promotion("standard"):  # optax mixes Python scalars with int32 step counts
                updates, state.opt_state = update(grads, state.opt_state, state.raw)
                updates = jax.tree.map(lambda u: state.scale * u, updates)
            if improved:
                state.best_step = updates
            state.raw = optax.apply_updates(state.raw, updates)
        row = {
            "step": step, "objective": value, "grad_norm": grad_norm, "skipped": skipped, "rejected": rejected,
            "scale": state.scale, "train_success": float(np.mean(np.asarray(metrics.success))),
            "rollouts": (state.history[-1]["rollouts"] if state.history else 0) + n,
            "wall_s": (state.history[-1]["wall_s"] if state.history else 0.0) + time.perf_counter() - t0,
        }  # fmt: skip
        if skipped:
            tqdm.write(f"step {step}: objective or gradient not finite, update skipped")
        if validate is not None and ((step + 1) % config.validate_every == 0 or step + 1 == config.steps):
            row["validation_success"] = validate(state.raw)
        state.history.append(row)
        state.step = step + 1
        bar.set_postfix(objective=f"{value:.4g}", grad=f"{grad_norm:.3g}", success=f"{row['train_success']:.2f}")
        if (step + 1) % config.checkpoint_every == 0 or step + 1 == config.steps:
            save_checkpoint(out, state, config_hash)
    raw, best, history = state.raw, state.best, state.history
    final = float(problem.values({k: v[None] for k, v in raw.items()}, problem.params)[0])
    if np.isfinite(final) and final < _lowest(history):
        return raw, final, history
    return best, _lowest(history), history


def _lowest(history: list[dict]) -> float:
    """The lowest finite objective of the history (inf when there is none)."""
    return min([h["objective"] for h in history if np.isfinite(h["objective"])], default=np.inf)
