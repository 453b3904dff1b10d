"""Ctrl-C that ends the command with exit code 130 and one line, at any moment, XLA
compilation included.

A KeyboardInterrupt is not a safe way out of JAX: Python runs its signal handler only between
bytecodes, so a SIGINT that arrives while XLA compiles waits until XLA returns; raised inside
one of JAX's callbacks (its garbage-collection hook) it is swallowed and the run goes on; and
the interpreter's shutdown with XLA's threads still busy can crash the process (exit 139).
Here the Python handler does nothing and the C-level handler writes to a pipe
(``signal.set_wakeup_fd``) that a watchdog thread reads: at once it prints one line and ends
the process with ``os._exit(130)``. Every file jaxquad writes is renamed into place when
complete, so what is on disk stays valid: a sweep's finished chunks, a tune checkpoint (both
continued with ``--resume``); a file being written is left as a temporary file that
``--resume`` removes. The handler is installed once the package is imported (``import jax``
takes the first second or two); a Ctrl-C before then is Python's own KeyboardInterrupt.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

EXIT_CODE = 130
RESUMABLE = ("sweep", "tune")  # the commands whose finished work a resumed run continues


def message(command: str) -> str:
    """The one line printed on Ctrl-C."""
    if command in RESUMABLE:
        return f"jaxquad {command}: interrupted; finished work is kept, continue with --resume"
    return f"jaxquad {command}: interrupted".replace("jaxquad :", "jaxquad:")


def install(command: str) -> None:
    """Make Ctrl-C end the process at once with one line and exit code 130 (main thread only,
    once per process); a process started with SIGINT ignored (a shell's background job) keeps
    ignoring it."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        return
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)

    def watchdog() -> None:
        while byte := os.read(read_end, 1):
            if byte[0] == signal.SIGINT:
                sys.stdout.flush()
                os.write(sys.stderr.fileno(), (message(command) + "\n").encode())
                os._exit(EXIT_CODE)

    signal.signal(signal.SIGINT, lambda signum, frame: None)  # the watchdog acts; the main thread goes on
    signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    threading.Thread(target=watchdog, name="jaxquad-interrupt", daemon=True).start()
