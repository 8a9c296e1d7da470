"""The checkpoint comparison's paired bootstrap on reports whose differences are known."""

import json

import numpy as np
import pytest

from commandline.exit_codes import CommandError
from perception.compare_reports import AVERAGE, Verdict, compare, main


def _report(scores: dict[str, list[float]], split: str = "test", checkpoint: str = "a.pt") -> dict:
    """A report of len(scores[...]) images; NaN leaves the affordance out of that image's ground truth."""
    n = len(next(iter(scores.values())))
    per_image = [{"id": f"{i:08d}", "fbeta_w": {a: v[i] for a, v in scores.items() if not np.isnan(v[i])}}
                 for i in range(n)]
    return {"split": split, "checkpoint": checkpoint, "per_image": per_image, "ap50": {"knife": 0.9}}


def test_a_uniform_gain_on_one_affordance_is_better_and_noise_alone_is_equal():
    rng = np.random.default_rng(1)
    cut = rng.uniform(0.4, 0.9, 120)
    grasp = rng.uniform(0.6, 0.9, 120)
    grasp[::3] = np.nan  # a third of the images show no handle
    base = _report({"cut": list(cut), "grasp": list(grasp)})
    noisy = np.clip(grasp + rng.normal(0, 0.02, 120), 0, 1)
    new = _report({"cut": list(cut + 0.05), "grasp": list(noisy)}, checkpoint="b.pt")
    rows = {r.name: r for r in compare(base, new, resamples=500)}
    assert rows["cut"].verdict is Verdict.BETTER and rows["cut"].difference == pytest.approx(0.05)
    # a paired gain that is the same on every image has (almost) no spread
    assert rows["cut"].low == pytest.approx(0.05, abs=1e-9) and rows["cut"].high == pytest.approx(0.05, abs=1e-9)
    assert rows["grasp"].verdict is Verdict.EQUAL and rows["grasp"].images == 80
    assert rows["grasp"].low < 0 < rows["grasp"].high
    # the average is of the per-affordance means, as perception.evaluate aggregates it
    assert rows[AVERAGE].base == pytest.approx((np.mean(cut) + np.nanmean(grasp)) / 2)
    worse = compare(new, base, resamples=500)
    assert worse[-1].verdict is Verdict.WORSE


def test_reports_of_other_images_or_splits_are_refused_in_one_line(tmp_path, capsys):
    a = _report({"cut": [0.5, 0.6, 0.7]})
    with pytest.raises(CommandError, match="different splits"):
        compare(a, _report({"cut": [0.5, 0.6, 0.7]}, split="test_novel"))
    with pytest.raises(CommandError, match="different images"):
        compare(a, _report({"cut": [0.5, 0.6]}))
    with pytest.raises(CommandError, match="different ground-truth affordances"):
        compare(a, _report({"cut": [0.5, 0.6, np.nan]}))
    base, new = tmp_path / "a.json", tmp_path / "b.json"
    base.write_text(json.dumps(a))
    new.write_text("{not json")
    assert main([str(base), str(new)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot read the report" in err[0] and "perception.evaluate --out" in err[0]
    new.write_text(json.dumps(_report({"cut": [0.4, 0.5, 0.6]})))
    out = tmp_path / "table.md"
    assert main([str(base), str(new), "--resamples", "200", "--markdown", str(out)]) == 1  # worse: exit 1
    assert "| **average** | 3 |" in out.read_text()
