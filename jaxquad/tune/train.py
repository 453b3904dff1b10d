"""Gradient tuning: Adam (optax) on the raw gains through the whole rollout, with gradient
clipping, a guard that skips (and logs) any step whose objective or gradient is not finite,
periodic validation, and checkpoints from which ``--resume`` continues exactly."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path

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


def save_checkpoint(
    out: Path, step: int, raw: Raw, opt_state, best: Raw, history: list[dict], config_hash: str
) -> None:
    """Write the optimiser's whole state and the best gains so far atomically (temporary file,
    then rename)."""
    arrays = {f"raw/{k}": np.asarray(v) for k, v in raw.items()}
    arrays |= {f"best/{k}": np.asarray(v) for k, v in best.items()}
    arrays |= {f"opt/{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(opt_state))}
    meta = json.dumps({"step": step, "history": history, "config_hash": config_hash})
    tmp = out / (CHECKPOINT + ".tmp.npz")
    np.savez(tmp, meta=np.asarray(meta), **arrays)
    os.replace(tmp, out / CHECKPOINT)


def load_checkpoint(out: Path, raw: Raw, opt_state, config_hash: str) -> tuple[int, Raw, object, Raw, list[dict]]:
    """The state saved by :func:`save_checkpoint`; refuses a checkpoint of another config."""
    with np.load(out / CHECKPOINT) as data:
        meta = json.loads(str(data["meta"]))
        if meta["config_hash"] != config_hash:
            raise ValueError(f"{out / CHECKPOINT}: written by a different tune config; use another --out")
        best = {k: jnp.asarray(data[f"best/{k}"], v.dtype) for k, v in raw.items()}
        raw = {k: jnp.asarray(data[f"raw/{k}"], v.dtype) for k, v in raw.items()}
        leaves, treedef = jax.tree.flatten(opt_state)
        opt_state = jax.tree.unflatten(treedef, [jnp.asarray(data[f"opt/{i}"], x.dtype) for i, x in enumerate(leaves)])
    return meta["step"], raw, opt_state, best, meta["history"]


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
    opt_state = opt.init(raw)
    start, history, best = 0, [], raw
    if (out / CHECKPOINT).exists():
        if not resume:
            raise ValueError(f"{out / CHECKPOINT} exists: pass --resume to continue it, or choose another --out")
        start, raw, opt_state, best, history = load_checkpoint(out, raw, opt_state, config_hash)
    update = jax.jit(opt.update)
    n = problem.n_samples
    bar = tqdm(range(start, config.steps), initial=start, total=config.steps, desc="gradient", disable=not progress)
    for step in bar:
        t0 = time.perf_counter()
        (value, metrics), grads = problem.value_and_grad(raw, problem.params)
        value = float(value)
        if np.isfinite(value) and value < _lowest(history):
            best = raw
        skipped = not (np.isfinite(value) and _finite(grads))
        grad_norm = float(optax.tree.norm(grads)) if not skipped else float("nan")
        if not skipped:
            with jax.numpy_dtype_promotion("standard"):  # optax mixes Python scalars with int32 step counts
                updates, opt_state = update(grads, opt_state, raw)
                raw = optax.apply_updates(raw, updates)
        row = {
            "step": step, "objective": value, "grad_norm": grad_norm, "skipped": skipped,
            "train_success": float(np.mean(np.asarray(metrics.success))),
            "rollouts": (history[-1]["rollouts"] if history else 0) + n,
            "wall_s": (history[-1]["wall_s"] if history else 0.0) + time.perf_counter() - t0,
        }  # fmt: skip
        if skipped:
            tqdm.write(f"step {step}: objective or gradient not finite, update skipped")
        if validate is not None and ((step + 1) % config.validate_every == 0 or step + 1 == config.steps):
            row["validation_success"] = validate(raw)
        history.append(row)
        bar.set_postfix(objective=f"{value:.4g}", grad=f"{grad_norm:.3g}", success=f"{row['train_success']:.2f}")
        if (step + 1) % config.checkpoint_every == 0 or step + 1 == config.steps:
            save_checkpoint(out, step + 1, raw, opt_state, best, history, config_hash)
    final = float(problem.values({k: v[None] for k, v in raw.items()}, problem.params)[0])
    if np.isfinite(final) and final < _lowest(history):
        return raw, final, history
    return best, _lowest(history), history


def _lowest(history: list[dict]) -> float:
    """The lowest finite objective of the history (inf when there is none)."""
    return min([h["objective"] for h in history if np.isfinite(h["objective"])], default=np.inf)
