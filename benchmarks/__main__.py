"""`python -m benchmarks [bench_x ...]`: run every (or the named) bench_*.py module's run(),
print its figures, and at the end the ratio table: every figure of this run divided by the
warm DDP iteration (ddp_warm_iter_n40_nu48) measured in the same run, with the targets."""

import importlib
import pkgutil
import sys

from benchmarks.harness import CLOCK, RESULTS_PATH, print_table, record
from benchmarks.report import YARDSTICK, ratio_table


def main() -> int:
    only = sys.argv[1:]
    print(f"clock: {CLOCK} (MCC_BENCH_CLOCK)")
    import benchmarks

    all_figures = {}
    for mod in sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__)):
        if not mod.startswith("bench_") or (only and mod not in only):
            continue
        print(f"[{mod}]", flush=True)
        figures = importlib.import_module(f"benchmarks.{mod}").run()
        print_table(figures)
        record(figures)
        all_figures.update(figures)
    print(f"wrote {RESULTS_PATH}")
    if YARDSTICK not in all_figures:
        print(f"{YARDSTICK} was not measured in this run (bench_mpc): no ratio table")
    else:
        print(ratio_table(all_figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
