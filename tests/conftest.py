"""The suite's guard against the hang of issue 31: no test may fork this process once JAX is loaded.

JAX runs threads of its own; a fork copies none of them but may copy a lock one of them held, and the child
then waits forever (JAX warns "os.fork() was called ... will likely lead to a deadlock"). Ray started in-process
forks (its processes have a ``preexec_fn``), and so does ``multiprocessing``'s ``fork`` method. A test that
needs either runs it in a fresh interpreter (``subprocess.run([sys.executable, ...])``, which forks without
running Python in the child) or with the ``spawn`` start method. Each test's time limit is
``[tool.pytest.ini_options] timeout`` (pytest-timeout).
"""

from __future__ import annotations

import os
import sys

import pytest

_forks_after_jax: list[int] = []


def _before_fork() -> None:
    if "jax" in sys.modules:
        _forks_after_jax.append(os.getpid())


os.register_at_fork(before=_before_fork)


@pytest.fixture(autouse=True)
def _no_fork_after_jax(request):
    _forks_after_jax.clear()
    yield
    if _forks_after_jax:
        _forks_after_jax.clear()
        pytest.fail(f"{request.node.nodeid} forked the test process after JAX was loaded (a fork can deadlock "
                    "there): run that part in a fresh interpreter (subprocess) or with the 'spawn' start method",
                    pytrace=False)
