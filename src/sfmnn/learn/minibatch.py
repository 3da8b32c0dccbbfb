"""One epoch of minibatch Adam as a single compiled lax.scan: the windows shuffled with a jax key,
cut into batches of `batch` (the last one padded and weighted by its size), one optimiser step per
batch. Shared by the benchmark's FF/LSTM baselines and the mode models' training."""

import jax
import jax.numpy as jnp
import optax


def minibatch_epoch(value_and_grad, optimizer, params, opt_state, key, arrays: tuple, batch: int, fixed: tuple = ()):
    """Run one epoch (trace it inside jax.jit). value_and_grad(params, *fixed, *batch_arrays, weight)
    returns (the batch's weighted mean loss, its gradient in params); arrays: per-window arrays with
    the window on axis 0; weight (batch,) is 1 for real windows and 0 for padding. Returns (params,
    opt_state, the epoch's mean loss over the windows)."""
    n = arrays[0].shape[0]
    steps = -(-n // batch)
    perm = jax.random.permutation(key, n)
    idx = jnp.concatenate([perm, jnp.zeros(steps * batch - n, perm.dtype)]).reshape(steps, batch)
    weight = (jnp.arange(steps * batch) < n).astype(jnp.float32).reshape(steps, batch)

    def step(carry, iw):
        params, opt_state = carry
        i, w = iw
        value, g = value_and_grad(params, *fixed, *(a[i] for a in arrays), w)
        updates, opt_state = optimizer.update(g, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), value * jnp.sum(w)

    (params, opt_state), losses = jax.lax.scan(step, (params, opt_state), (idx, weight))
    return params, opt_state, jnp.sum(losses) / n


__all__ = ["minibatch_epoch"]
