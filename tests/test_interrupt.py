"""Ctrl-C ends a command with exit code 130 and one line on stderr once its handler is in
place (right after the package is imported), while tracing and while XLA compiles, where a
KeyboardInterrupt used to end in a segfault (exit code 139) or be swallowed by JAX's
garbage-collection hook. Subprocesses, since a signal is what is tested."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.parametrize("after_s", [0.5, 3.0])
def test_ctrl_c_exits_130_with_one_line(tmp_path, after_s):
    """SIGINT 0.5 s and 3 s after the handler is in place (building and tracing, or compiling the
    0.2 s horizon; on a fast machine, writing the figures: metrics.json is then already written,
    and whole). The process says on stdout when the handler is installed, so a slow start (JAX's
    import under load) cannot move the signal before it."""
    env = dict(os.environ, JAXQUAD_LOG_DIR=str(tmp_path / "logs"))
    # SIGINT restored first: a shell starts background jobs with it ignored, which jaxquad respects
    restore = "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    restore += "import jaxquad.cli.interrupt as hook; install = hook.install; "
    restore += "hook.install = lambda command: (install(command), print('installed', flush=True)); "
    restore += "sys.argv = ['jaxquad', *sys.argv[1:]]; runpy.run_module('jaxquad', run_name='__main__')"
    command = [sys.executable, "-c", restore, "simulate", "--scenario", "B", "--T", "0.2", "--out", "run"]
    run = subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert run.stdout.readline().strip() == "installed"
    time.sleep(after_s)
    if run.poll() is not None:
        pytest.skip("the run ended before the signal")
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    assert err.count("\n") == 1 and err.startswith("jaxquad simulate: interrupted"), err
    written = tmp_path / "run" / "metrics.json"
    assert not written.exists() or "pos_rmse" in json.loads(written.read_text())
