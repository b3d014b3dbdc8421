import os


os.environ.setdefault("MPLBACKEND", "Agg")
# Tests check correctness, not speed: the lowest XLA CPU optimisation level compiles the
# Newton solves about three times faster.
if "--xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0"
    ).strip()

import jax  # noqa: E402


jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
