"""Accuracy study (issue: does GCF beat its Base?): every variant under one budget per scene.

Drives ``gcf train`` and ``gcf eval`` for each (data, variant, seed). Each finished run leaves
``studies/results/accuracy/<data>-<variant>-s<seed>.json``, so the study resumes run by run after an
interruption (unfinished training resumes from its last.pt). ``--summary`` merges the finished
runs into ``studies/results/accuracy-<date>.{json,md}`` and the validation-curve plots.

    python -m studies.accuracy                # run what is missing, in priority order
    python -m studies.accuracy --workers 2    # two runs at a time, 1 thread each
    python -m studies.accuracy --summary      # only merge finished runs

Small models train faster as parallel single-threaded runs than as one multi-threaded run: on 2
cores two 1-thread runs gave 1.5x the samples/s of one 2-thread run (981 against 649).

This file only drives: the plan and the runs are `accuracy_plan`, the records
`accuracy_results`, the tables and plots `accuracy_report`.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from studies import accuracy_plan, accuracy_report, accuracy_results, runner


def run_and_record(job: accuracy_plan.Job, threads: int) -> str:
    try:
        record = accuracy_plan.run(job, threads)
    except subprocess.CalledProcessError as err:  # keep going; a rerun resumes it
        return f"run {job.name} failed ({err}); see its train.log"
    accuracy_results.write_run(job.name, record)
    metrics = record["test"][job.variant]
    return (f"done {job.name}: test minADE {metrics['minADE']:.3f} minFDE "
            f"{metrics['minFDE']:.3f} in {record['wall_s_this_session'] / 60:.1f} min")


def summarize() -> Path:
    """Merge the finished runs; write their report, the README block and the curves."""
    runs = accuracy_results.load_runs()
    stem = accuracy_results.summary_stem()
    out = accuracy_results.write_summary(runs, stem)
    print(f"{out}: {len(runs)} runs")
    if runs:
        text = accuracy_report.report(runs)
        stem.with_suffix(".md").write_text(text)
        print(text)
        accuracy_report.embed_in_readme(text, stem.with_suffix(".md").name)
        accuracy_report.embed_in_readme(accuracy_report.targets(runs),
                                        stem.with_suffix(".md").name, block="study-targets")
        accuracy_report.plot_curves(runs, stem.parent)
    return out


def summarize_in_fresh_process() -> None:
    """``--summary`` in a fresh process: a study runs for hours, and the tables of a run that
    lands should come from the report code as it is then, not as it was when the study began."""
    subprocess.run([sys.executable, "-m", "studies.accuracy", "--summary"], check=False,
                   cwd=runner.ROOT)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--summary", action="store_true", help="only merge finished runs")
    parser.add_argument("--only", nargs="*", help="data names to run (default: all)")
    parser.add_argument("--runs", nargs="*", help="run names to run, e.g. synth-gcf-s2; "
                        "they run in the plan's order, not the order given (default: all)")
    parser.add_argument("--workers", type=int, default=1, help="runs trained at the same time")
    parser.add_argument("--threads", type=int, help="torch threads per run (default: the "
                        "cores divided among the workers)")
    args = parser.parse_args()
    threads = args.threads or max(1, len(os.sched_getaffinity(0)) // args.workers)
    if not args.summary:
        jobs = [job for job in accuracy_plan.plan()
                if not accuracy_results.is_finished(job.name)
                and (not args.only or job.data in args.only)
                and (not args.runs or job.name in args.runs)]
        print(f"{len(jobs)} runs to go, {args.workers} at a time, {threads} thread(s) each",
              flush=True)
        runner.run_all(jobs, lambda job: run_and_record(job, threads), args.workers,
                       after_each=summarize_in_fresh_process)
    summarize()


if __name__ == "__main__":
    main()
