"""Success-rate evaluation over many seeded episodes: a process pool (default) or Ray, results appended as JSON
lines as each episode finishes, a report with Wilson intervals, learned vs oracle side by side.

- `jobs`: what one episode is (`EpisodeJob`), what produced a result (`RunIdentity`), running it (`run_job`);
- `store`: the JSON-lines results file; what a rerun may reuse (same identity, never an `error`);
- `runner`: in this process, a pool of worker processes or Ray; crash isolation and Ctrl-C;
- `report`: summaries, Wilson intervals, JSON and markdown.
"""

from pour.evaluate.jobs import (
    ERROR,
    EpisodeJob,
    EpisodePlan,
    OutputUnwritable,
    RunIdentity,
    identity_of,
    recording_path,
    run_job,
)
from pour.evaluate.report import ModeSummary, markdown_report, summarise, wilson_interval, write_report
from pour.evaluate.runner import EvaluationInterrupted, run_evaluation, threads_per_worker
from pour.evaluate.store import (
    ResultsConflict,
    ResultsCorrupt,
    ResultsLocked,
    ResultsStore,
    ResultsWriteFailed,
    load_results,
)

__all__ = [
    "ERROR",
    "EpisodeJob",
    "EpisodePlan",
    "EvaluationInterrupted",
    "ModeSummary",
    "OutputUnwritable",
    "ResultsConflict",
    "ResultsCorrupt",
    "ResultsLocked",
    "ResultsStore",
    "ResultsWriteFailed",
    "RunIdentity",
    "identity_of",
    "load_results",
    "markdown_report",
    "recording_path",
    "run_evaluation",
    "run_job",
    "summarise",
    "threads_per_worker",
    "wilson_interval",
    "write_report",
]
