"""`python -m benchmarks`: run every bench_*.py module's run() and print one table."""

import importlib
import pkgutil
import sys

from benchmarks.harness import RESULTS_PATH, print_table, record


def main() -> int:
    only = sys.argv[1:]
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
