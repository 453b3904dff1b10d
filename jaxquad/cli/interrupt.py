"""Ctrl-C that ends the command with exit code 130 at any moment, XLA compilation included.

Python runs a signal handler only between bytecodes, so a SIGINT that arrives while the main
thread is inside XLA (compiling or running) waits until XLA returns, and a KeyboardInterrupt
raised there, or the interpreter's shutdown with XLA's threads still busy, can crash the
process (exit 139). Here the C-level signal handler also writes to a pipe
(``signal.set_wakeup_fd``) that a watchdog thread reads: when the main thread has not
reached the Python handler within ``GRACE_S``, or at a second Ctrl-C, the watchdog prints one
line and ends the process with ``os._exit(130)``. Every file jaxquad writes is renamed into
place when complete, so what is on disk stays valid (a sweep's finished chunks, a tune
checkpoint).
"""

from __future__ import annotations

import os
import signal
import sys
import threading

GRACE_S = 1.0  # s the main thread has to reach Python's handler before the process is ended
EXIT_CODE = 130


def _exit(message: str) -> None:
    print(message, file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(EXIT_CODE)


def install(command: str) -> None:
    """Install the handler and its watchdog (main thread only, once per process)."""
    reached = threading.Event()
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)

    def handler(signum, frame) -> None:
        if reached.is_set():  # a second Ctrl-C: no more waiting for the clean-up
            _exit(f"jaxquad {command}: interrupted")
        reached.set()
        raise KeyboardInterrupt

    def watchdog() -> None:
        count = 0
        while byte := os.read(read_end, 1):
            count += byte[0] == signal.SIGINT
            if count > 1 or (count and not reached.wait(GRACE_S)):
                _exit(f"jaxquad {command}: interrupted")

    signal.signal(signal.SIGINT, handler)
    signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    threading.Thread(target=watchdog, name="jaxquad-interrupt", daemon=True).start()
