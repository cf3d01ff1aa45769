"""Cold start: CPU seconds of what a fresh machine (or a Colab session) pays before the first
results, with an empty numba cache, against the same work with the cache filled (same run).

Each case runs in a new Python process with ``NUMBA_CACHE_DIR`` set to a new empty folder
(numba then compiles every kernel the case needs and caches it there); the same case run
again with that folder is the warm baseline. CPU time is the child's user + system time.

Cases:
- ``thesis step``: build the thesis controller and take its first steps;
- ``four arms after``: the same, then one four-arm step (what four arms add);
- ``cli thesis``: ``uaibot-davinci thesis`` (the whole command: run, pages, plots);
- ``distance``: one ``ud.distance`` call.

Usage: python benchmarks/bench_cold_start.py [--cases thesis,four,cli,distance]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

THESIS = ("import uaibot_davinci as ud; s = ud.scenes.thesis(); "
          "ud.QPController(s.arm, target=s.target, obstacles=s.walls, chest=s.chest)"
          ".run(s.q_start, max_steps=3)")
FOUR = (THESIS + "; f = ud.scenes.four_arms(); ud.MultiArmController(f.davinci.arms, f.targets, "
        "obstacles=f.obstacles, chest=f.chest).run(f.q_start, max_steps=2)")
DISTANCE = ("import uaibot_davinci as ud; "
            "ud.distance(ud.Box(width=0.1, depth=0.2, height=0.3), ud.Cylinder(radius=0.1, height=0.2))")


def cpu_of(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="thesis,four,cli,distance")
    args = ap.parse_args()
    out = tempfile.mkdtemp()
    cases = {"thesis": ("thesis step", [sys.executable, "-c", THESIS]),
             "four": ("thesis step + four arms", [sys.executable, "-c", FOUR]),
             "cli": ("cli thesis", [sys.executable, "-c",
                                    "import sys; from uaibot_davinci.cli import main; "
                                    f"sys.exit(main(['thesis', '--out', {out!r}, '--quiet']))"]),
             "distance": ("ud.distance", [sys.executable, "-c", DISTANCE])}
    print(f"{'case':<26} {'cold CPU s':>10} {'cold wall s':>11} {'warm CPU s':>10} {'cold/warm':>9}")
    for key in args.cases.split(","):
        label, cmd = cases[key]
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache, UAIBOT_DAVINCI_COMPILE_NOTICE="0")
            cold, wall = cpu_of(cmd, env)
            warm, _ = cpu_of(cmd, env)
        print(f"{label:<26} {cold:10.1f} {wall:11.1f} {warm:10.2f} {cold / warm:9.1f}")


if __name__ == "__main__":
    main()
