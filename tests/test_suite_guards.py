"""The suite cannot hang (issue 31, section 9): a test that forks after JAX is loaded fails at once, and a test
that runs past its time limit is stopped. Each is planted in a throwaway test file run by a pytest of its own,
with this suite's conftest and settings."""

import shutil
import subprocess
import sys
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def _pytest(tmp_path: Path, body: str, *args: str) -> subprocess.CompletedProcess:
    shutil.copy(TESTS / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_planted.py").write_text(body)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "addopts=-ra",
                           "--rootdir", str(tmp_path), "-c", str(TESTS.parent / "pyproject.toml"), *args,
                           str(tmp_path / "test_planted.py")],
                          capture_output=True, text=True, timeout=240, cwd=tmp_path)


def test_a_fork_after_jax_fails_the_test_that_forked(tmp_path):
    res = _pytest(tmp_path, "import os, sys\n"
                            "import jax\n"
                            "def test_forks():\n"
                            "    pid = os.fork()\n"
                            "    if pid == 0:\n"
                            "        os._exit(0)\n"
                            "    os.waitpid(pid, 0)\n"
                            "def test_runs_a_subprocess():\n"
                            "    import subprocess\n"
                            "    subprocess.run([sys.executable, '-c', 'pass'], check=True)\n")
    assert res.returncode == 1, res.stdout[-2000:]
    assert "test_planted.py::test_forks forked the test process after JAX was loaded" in res.stdout
    assert "ERROR test_planted.py::test_forks" in res.stdout
    assert "2 passed, 1 error" in res.stdout   # the subprocess test passes: a fresh interpreter is the way


def test_a_test_past_its_time_limit_is_stopped(tmp_path):
    t0 = time.monotonic()
    res = _pytest(tmp_path, "import time\n"
                            "def test_hangs():\n"
                            "    time.sleep(600)\n", "-o", "timeout=3")
    assert time.monotonic() - t0 < 120
    assert res.returncode != 0
    assert "Timeout" in res.stdout + res.stderr


def test_the_suite_has_a_time_limit_per_test(pytestconfig):
    assert 0 < float(pytestconfig.getini("timeout")) <= 600
