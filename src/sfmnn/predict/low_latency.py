"""The low-latency set-up for a control loop that calls the Predictor: one call at the start of the
process, before its first jax computation (XLA reads its flags and sizes its threads once).

    import sfmnn.predict.low_latency
    sfmnn.predict.low_latency.setup(core=1)   # then build the Predictor and loop

It does two things, measured on a shared 2-core machine in docs/benchmarks.md (Predictor):

- XLA_FLAGS gets `xla_cpu_small_while_loop_byte_threshold`: XLA's CPU backend then runs each while
  loop (the rollout's and the goal filter's jax.lax.scan) as one compiled function instead of one
  dispatched kernel per fused loop of its body (~13 per rollout step), which dominates for small
  crowds. The Predictor's answers stay the same (tested: bit-identical in open space, within 1e-5 m
  with walls); other computations change in the last bits (training, for one), so it is not
  sfmnn's default.
- core: the calling thread is pinned to that CPU core (os.sched_setaffinity), and with it every
  thread started afterwards, XLA's worker threads among them (threads that already run, numpy's
  BLAS pool say, keep theirs). Each call's hand-over between the calling thread and XLA's threads
  then stays on one core, which saves a cross-core hand-over per call (docs/benchmarks.md has the
  figures). It slows big kernels that XLA splits over cores (large scenes with walls).

The user's own XLA_FLAGS setting of xla_backend_extra_options is kept as it is.
"""

import os
import sys

from sfmnn.errors import InputError

SMALL_LOOPS = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000"


def setup(core: int | None = None) -> None:
    """Apply the low-latency set-up (module docstring); core: CPU index to pin the calling thread
    and the threads it starts to, or None to leave the affinity alone. InputError if jax has already started its backend (too late
    for both) or core is not one this process may run on."""
    if core is not None:
        if isinstance(core, bool) or not isinstance(core, int):
            raise InputError(f"core must be a CPU index (an int) or None, got {core!r}")
        if not hasattr(os, "sched_setaffinity"):
            raise InputError("pinning to a core needs os.sched_setaffinity (Linux); use core=None here")
        allowed = os.sched_getaffinity(0)
        if core not in allowed:
            raise InputError(f"core {core!r} is not one this process may run on: {sorted(allowed)}")
    if _backend_started():
        raise InputError("sfmnn.predict.low_latency.setup() must run before the process's first jax computation")
    if core is not None:
        os.sched_setaffinity(0, {core})
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_backend_extra_options" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {SMALL_LOOPS}".strip()


def _backend_started() -> bool:
    """Whether jax has started a backend (jax's own, non-public check; False if it has none)."""
    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge

    return getattr(xla_bridge, "backends_are_initialized", lambda: False)()
