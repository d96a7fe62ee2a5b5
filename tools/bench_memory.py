#!/usr/bin/env python3
"""Peak memory of `chadc-sitl sim` against simulated duration: the recording is streamed to
disk, so the peak resident set size should not grow with the duration.

    tools/bench_memory.py [--bin target/release/chadc-sitl] [--scenario mission/paper/scenario1.toml]
                          [--durations 100,1000,10000,100000] [--rate 1]

For each duration it runs `sim SCENARIO --set run.duration_s=D --rate R` (figures on), reads the
child's peak RSS from the kernel (wait4), and prints one line per duration and the ratio of the
largest peak to the smallest. Exits non-zero if a run fails. The output directories are removed.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time


def main() -> int:
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default=os.path.join(repo, "target", "release", "chadc-sitl"))
    ap.add_argument("--scenario", default=os.path.join(repo, "mission", "paper", "scenario1.toml"))
    ap.add_argument("--durations", default="100,1000,10000,100000")
    ap.add_argument("--rate", default="1")
    a = ap.parse_args()
    durations = [float(d) for d in a.durations.split(",")]
    print(f"{'duration (s)':>14} {'steps':>12} {'wall (s)':>9} {'CSV (MB)':>9} {'peak RSS (MB)':>14}")
    peaks = []
    for d in durations:
        out = tempfile.mkdtemp(prefix="chadc-bench-memory-")
        try:
            cmd = [a.bin, "sim", a.scenario, "--set", f"run.duration_s={d:g}", "--rate", a.rate, "--out", out]
            t0 = time.monotonic()
            p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            _, status, usage = os.wait4(p.pid, 0)
            p.returncode = os.waitstatus_to_exitcode(status)
            wall = time.monotonic() - t0
            err = p.stderr.read().decode() if p.stderr else ""
            if p.returncode not in (0, 2) or not os.path.exists(os.path.join(out, "summary.json")):
                print(f"{' '.join(cmd)} failed ({p.returncode}): {err}", file=sys.stderr)
                return 1
            with open(os.path.join(out, "summary.json")) as f:
                steps = json.load(f)["steps"]
            csv_mb = os.path.getsize(os.path.join(out, "timeseries.csv")) / 1e6
            peak_mb = usage.ru_maxrss / 1024  # kilobytes on Linux
            peaks.append(peak_mb)
            print(f"{d:>14g} {steps:>12} {wall:>9.1f} {csv_mb:>9.1f} {peak_mb:>14.1f}", flush=True)
        finally:
            shutil.rmtree(out, ignore_errors=True)
    print(f"largest / smallest peak RSS: {max(peaks) / min(peaks):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
