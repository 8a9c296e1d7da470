"""Two evaluations compared seed by seed: did the candidate get worse than the baseline, on which seeds, in which
class and family, and is the difference more than chance.

    python -m pour.compare BASE CANDIDATE [--out reports/compare] [--junit compare.xml] [--alpha 0.05]
                                          [--max-drop POINTS]

- `pairing`: reading the two evaluations, pairing their episodes, what was left out, identity differences;
- `analysis`: per mode and per class, family and failure reason: successes, flips, McNemar, bootstrap; the
  verdict;
- `rerun`: the `run_demo.py` command that reruns and records a flipped episode on each side;
- `output`: markdown, JSON, PNG and JUnit XML;
- `cli`: the command line (`python -m pour.compare`, and `run_demo.py --baseline`).
"""

from pour.compare.analysis import Comparison, ModeComparison, compare
from pour.compare.cli import CompareOptions, run_comparison
from pour.compare.pairing import ComparisonInputError, Evaluation, Pairing, load_evaluation, pair

__all__ = ["CompareOptions", "Comparison", "ComparisonInputError", "Evaluation", "ModeComparison", "Pairing",
           "compare", "load_evaluation", "pair", "run_comparison"]
