"""Compile time of each command, cold (an empty persistent compilation cache) and warm (the same
command again), each in a fresh process.

    python benchmarks/compile_times.py [--smoke] [--json FILE]

A command's compile time is what JAX reports for tracing, lowering and compiling (or loading
from the cache) every program it builds (``jax.monitoring`` duration events), summed, and for
the warm run also the wall time those events cover (the union of their intervals: on several
devices each device compiles or loads its copy of a program side by side with the others, so
the sum overstates the wait); the table also names the longest single program. The commands:
``simulate --scenario A``, the demo sweep at a short horizon (the program does not depend on
the horizon's length), the headline ``tune robust`` at its smoke size with the default hybrid
(two CMA-ES generations, which need not stall, so it may compute no gradient) and with
``--method adam`` (one gradient step), and ``attack default`` for one step.
``--smoke`` runs only ``simulate`` and checks that the script runs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

HEADERS = [
    "command",
    "cold compile (s)",
    "warm compile (s)",
    "warm compile, wall (s)",
    "longest program (cold, s)",
    "cold wall (s)",
    "warm wall (s)",
]
COMMANDS = {
    "simulate": ["simulate", "--scenario", "A"],
    "sweep": ["sweep", "default", "--smoke", "--no-plots", "--quiet"],
    "tune": ["tune", "robust", "--smoke", "--no-baselines", "--quiet"],
    "tune --method adam": ["tune", "robust", "--method", "adam", "--smoke", "--no-baselines", "--quiet"],
    "attack": ["attack", "default", "--steps", "1", "--restarts", "1", "--no-progress"],
}
# run in the child: sum JAX's compile events and the wall time they cover, run the command, print them last
CHILD = """
import json, sys, time, jax.monitoring
EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
          "/jax/core/compile/backend_compile_duration")
per_program, spans = {}, []
def listen(event, duration, fun_name=None, **kwargs):
    if event in EVENTS:
        per_program[fun_name] = per_program.get(fun_name, 0.0) + duration
        end = time.perf_counter()  # an event is reported as it ends
        spans.append((end - duration, end))
jax.monitoring.register_event_duration_secs_listener(listen)
from jaxquad.cli import main
code = main(sys.argv[1:])
wall, reach = 0.0, float("-inf")  # the union of the events' intervals: the devices compile side by side
for start, end in sorted(spans):
    wall += max(0.0, end - max(start, reach))
    reach = max(reach, end)
print(json.dumps({"code": code, "compile_s": sum(per_program.values()), "compile_wall_s": wall,
                  "longest": max(per_program.items(), key=lambda kv: kv[1], default=(None, 0.0))}), file=sys.stderr)
"""


def run(argv: list[str], out: Path, cache: Path) -> dict:
    """One command in a fresh process with the cache folder ``cache``: its compile sums and wall time."""
    env = {**os.environ, "JAXQUAD_CACHE_DIR": str(cache)}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", CHILD, *argv, "--out", str(out), "--overwrite"], env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - start
    lines = done.stderr.strip().splitlines()
    if done.returncode != 0 or not lines:
        raise SystemExit(f"{' '.join(argv)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return json.loads(lines[-1]) | {"wall_s": wall}


def main() -> None:
    parser = _common.parser(__doc__, "the same commands (each already small)", repeats=1, smoke="simulate only")
    parser.add_argument("--json", type=Path, help="write {command: {cold, warm}} here")
    args = parser.parse_args()
    _common.use_host_devices(args.devices)
    info = _common.machine()
    _common.print_machine(info)
    commands = {"simulate": COMMANDS["simulate"]} if args.smoke else COMMANDS
    rows, result = [], {}
    with tempfile.TemporaryDirectory(prefix="jaxquad_compile_") as folder:
        for name, argv in commands.items():
            cache = Path(folder) / f"cache_{name.replace(' ', '_')}"
            cold = run(argv, Path(folder) / f"{name}_cold", cache)
            warm = run(argv, Path(folder) / f"{name}_warm", cache)
            result[name] = {"cold": cold, "warm": warm}
            longest = f"{cold['longest'][1]:.1f} ({cold['longest'][0]})"
            rows.append([f"jaxquad {' '.join(argv)}", f"{cold['compile_s']:.1f}", f"{warm['compile_s']:.1f}",
                         f"{warm['compile_wall_s']:.1f}", longest,
                         f"{cold['wall_s']:.1f}", f"{warm['wall_s']:.1f}"])  # fmt: skip
            _common.print_row(HEADERS, rows[-1])
    print()
    print(_common.table(HEADERS, rows))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
