"""Mutation testing of the safety-critical modules with mutmut, outside the default test run.

    uv run python -m tests.mutation                  # every set, 2 workers
    uv run python -m tests.mutation calibration gait # some sets
    uv run python -m tests.mutation --report         # only print the last results again

mutmut (configured in pyproject.toml, ``[tool.mutmut]``) copies ``app/`` into ``mutants/``,
mutates the modules listed there and, for each mutant, runs the tests of the selection that call
the mutated function. This script runs it for one set of functions at a time and prints, per
set and per function, how many mutants the tests killed and how many survived.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MUTANTS_DIR = ROOT / "mutants"


@dataclass(frozen=True)
class Scope:
    """The functions of one module that a set mutates (``Class.method`` for a method), or all of
    them when ``functions`` is empty. mutmut mutates function bodies only: not module or class
    level code, and not decorated functions other than static and class methods."""

    module: str
    functions: tuple[str, ...] = ()

    def covers(self, module: str, qualname: str) -> bool:
        if module != self.module:
            return False
        return not self.functions or qualname in self.functions


SETS: dict[str, tuple[Scope, ...]] = {
    "calibration": (Scope("app.servo.calibration"),),
    "streamer": (Scope("app.servo.streamer"),),
    # The problem finder: what turns a solved plan into located, one-line problems.
    "gait": (
        Scope(
            "app.planning.gait",
            ("_find_problems", "_located", "_distinct_decimals", "support_gaps"),
        ),
    ),
    # The API's token and remote-hardware rules, the request guard (Origin, body size), and the
    # serial port rule.
    "security": (
        Scope("app.api.deps"),
        Scope("app.api.app", ("guard_request",)),
        Scope("app.access.ports"),
    ),
    # The Host and Origin rules of both servers, and the designer's token gate and STOP.
    "designer": (Scope("app.access.hosts"), Scope("app.ui.token_gate"), Scope("app.ui.access")),
}

KILLED = {"killed", "timeout", "segfault", "caught by type check"}
NOT_KILLED = {"survived", "no tests"}


def status_of(exit_code: int | None) -> str:
    from mutmut.stats import status_by_exit_code

    return status_by_exit_code[exit_code]


def module_and_function(mutant: str) -> tuple[str, str]:
    """``app.servo.streamer.xǁStreamerǁ_run__mutmut_3`` -> (``app.servo.streamer``,
    ``Streamer._run``)."""
    mangled = mutant.partition("__mutmut_")[0]
    module, _, function = mangled.rpartition(".")
    if function.startswith("xǁ"):
        _, class_name, method = function.split("ǁ")
        return module, f"{class_name}.{method}"
    return module, function.removeprefix("x_")


def load_results() -> dict[str, int | None]:
    """Every generated mutant and its mutmut exit code (None: not run yet)."""
    results: dict[str, int | None] = {}
    for meta in sorted(MUTANTS_DIR.glob("app/**/*.py.meta")):
        results.update(json.loads(meta.read_text())["exit_code_by_key"])
    return results


def in_set(name: str, mutant: str) -> bool:
    module, function = module_and_function(mutant)
    return any(scope.covers(module, function) for scope in SETS[name])


def run_mutmut(names: list[str], workers: int) -> None:
    command = [sys.executable, "-m", "mutmut", "run", "--max-children", str(workers), *names]
    if subprocess.run(command, cwd=ROOT, check=False).returncode != 0:
        # e.g. the selected tests fail without a mutant: no result of this run could be trusted
        raise SystemExit(f"mutmut failed for {' '.join(names)}: see its output above")


def globs_of(name: str) -> list[str]:
    """mutmut's name patterns for the mutants of a set."""
    globs = []
    for scope in SETS[name]:
        if not scope.functions:
            globs.append(f"{scope.module}.*")
        for function in scope.functions:
            class_name, _, method = function.rpartition(".")
            mangled = f"xǁ{class_name}ǁ{method}" if class_name else f"x_{function}"
            globs.append(f"{scope.module}.{mangled}__mutmut_*")
    return globs


def report(names: list[str]) -> dict:
    results = load_results()
    summary: dict = {}
    for name in names:
        mutants = {m: status_of(code) for m, code in results.items() if in_set(name, m)}
        by_function: dict[str, Counter] = {}
        for mutant, status in mutants.items():
            module, function = module_and_function(mutant)
            by_function.setdefault(f"{module}:{function}", Counter())[status] += 1
        counts = Counter(mutants.values())
        killed = sum(counts[s] for s in KILLED)
        survived = sum(counts[s] for s in NOT_KILLED)
        summary[name] = {
            "total": len(mutants),
            "killed": killed,
            "survived": counts["survived"],
            "no_tests": counts["no tests"],
            "other": {s: n for s, n in counts.items() if s not in KILLED | NOT_KILLED},
            "survival_rate": round(survived / len(mutants), 3) if mutants else None,
            "by_function": {f: dict(c) for f, c in sorted(by_function.items())},
            "survivors": sorted(m for m, s in mutants.items() if s in NOT_KILLED),
        }
        rate = summary[name]["survival_rate"]
        print(
            f"{name:12} {survived:4} of {len(mutants):4} survived "
            f"({'-' if rate is None else f'{100 * rate:.1f} %'}): killed {killed}, "
            f"survived {counts['survived']}, no tests {counts['no tests']}"
            + (f", other {summary[name]['other']}" if summary[name]["other"] else "")
        )
        for function, c in sorted(by_function.items()):
            dead, alive = sum(c[s] for s in KILLED), sum(c[s] for s in NOT_KILLED)
            print(f"    {function:50} {alive:3} of {sum(c.values()):3} survived, {dead:3} killed")
    return summary


def print_diffs(mutants: list[str]) -> None:
    """The changed lines of each mutant (``uv run mutmut show NAME`` gives the whole diff)."""
    from mutmut.mutation.diff_apply import get_diff_for_mutant

    for mutant in mutants:
        module, _ = module_and_function(mutant)
        diff = get_diff_for_mutant(mutant, path=Path(*module.split(".")).with_suffix(".py"))
        changed = [line for line in diff.splitlines()[2:] if line[:1] in "-+"]
        print(f"# {mutant}", *changed, sep="\n")


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m tests.mutation",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("sets", nargs="*", help=f"some of {', '.join(SETS)} (default: every set)")
    parser.add_argument("--workers", type=int, default=2, help="mutmut processes (default 2)")
    parser.add_argument("--fresh", action="store_true", help="delete mutants/ first (no cache)")
    parser.add_argument("--report", action="store_true", help="only print the last results")
    parser.add_argument(
        "--resume", action="store_true", help="run only the mutants without a result yet"
    )
    parser.add_argument("--json", type=Path, help="also write the summary to this file")
    parser.add_argument("--diffs", action="store_true", help="print each survivor's change")
    args = parser.parse_args()
    unknown = sorted(set(args.sets) - set(SETS))
    if unknown:
        parser.error(f"no set named {', '.join(unknown)}: the sets are {', '.join(SETS)}")
    names = args.sets or list(SETS)
    os.chdir(ROOT)  # mutmut reads its configuration and mutants/ from the working directory
    if not args.report:
        if args.fresh and MUTANTS_DIR.exists():
            shutil.rmtree(MUTANTS_DIR)
        for name in names:
            if args.resume:
                left = [m for m, code in load_results().items() if code is None and in_set(name, m)]
                if left:
                    run_mutmut(left, args.workers)
            else:
                run_mutmut(globs_of(name), args.workers)
    if not MUTANTS_DIR.exists():
        parser.error("no mutants/ yet: run without --report first")
    summary = report(names)
    if args.diffs:
        print_diffs([m for name in names for m in summary[name]["survivors"]])
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
