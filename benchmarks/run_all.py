"""Run every benchmark script in this folder (`make bench`; `make bench-quick` adds --quick).

A benchmark script is any benchmarks/*.py other than this one and files starting with "_"
(drivers/ holds the per-code run scripts the benchmarks spawn). Each runs in its own
process with this interpreter, one after another (timings must not share the cores);
results go to benchmarks/results/. Exit status 1 if any failed.
"""
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv):
    extra = ["--quick"] if "--quick" in argv else []
    scripts = sorted(p for p in HERE.glob("*.py") if p.name != "run_all.py"
                     and not p.name.startswith("_"))
    failed = []
    for script in scripts:
        print(f"== {script.name} {' '.join(extra)}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, str(script), *extra])
        print(f"== {script.name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} "
              f"in {time.perf_counter() - t0:.1f} s\n", flush=True)
        if rc:
            failed.append(script.name)
    print(f"{len(scripts) - len(failed)}/{len(scripts)} benchmarks ok"
          + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
