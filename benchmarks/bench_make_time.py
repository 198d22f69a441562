"""``gymnasium.make`` time of a prepared object in a fresh process (cold: no in-process model cache).

    python -m benchmarks.bench_make_time [--object bleach_cleanser] [--repeats 5]

Each repeat starts a new Python process that imports dexbench and times one ``gymnasium.make`` (the asset is
read from the cache and the scene compiled). ``benchmarks/test_bench_env.py::test_make_time_prepared_object``
measures the warm case (later makes in the same process, where MuJoCo reuses decoded mesh files).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys

CODE = """
import time, gymnasium, dexbench
from dexbench_assets import prepare
from dexbench.objects import get_object
prepare(get_object({name!r}).mesh_request(), progress=False)  # must already be cached: fails loudly if not
t = time.perf_counter()
env = gymnasium.make(dexbench.env_id({name!r}))
print(time.perf_counter() - t)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="bleach_cleanser")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    times = []
    for _ in range(args.repeats):
        out = subprocess.run(
            [sys.executable, "-c", CODE.format(name=args.object)], capture_output=True, text=True, check=True
        )
        times.append(float(out.stdout.strip().splitlines()[-1]))
    print(
        f"{args.object}: gymnasium.make in a fresh process: median {statistics.median(times):.3f} s, "
        f"min {min(times):.3f} s, max {max(times):.3f} s over {len(times)} runs"
    )


if __name__ == "__main__":
    main()
