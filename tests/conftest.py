import os


os.environ.setdefault("MPLBACKEND", "Agg")

from gasgrain import compilation  # noqa: E402


# The tests compile with exactly the XLA flags of the command line (XLA:CPU's classic
# emitters, LLVM optimisation level 1: README "Compilation"), so CI tests the code as users
# run it. They compile faster than the optimisation level 0 the suite used before, and the
# solves run 3-6 times faster.
compilation.use_fast_xla_flags()

import jax  # noqa: E402


jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

# The persistent compilation cache (README "Compilation cache") serves the tests too: programs
# that several tests (or test processes) build are compiled once, and a second `make test`
# reuses every program. GASGRAIN_NO_CACHE=1 turns it off (CI starts from an empty cache).
compilation.enable_cache()
# In-process CLI tests compare stderr line by line; the compile note is tested in subprocesses
# (tests/test_compilation_cache.py).
compilation._state["announced"] = True
