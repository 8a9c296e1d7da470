"""The paper's mask-size study (Table III): the branch variants, the fresh-branch start on a frozen detector,
and the report's computed statements."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from perception.ablation_mask_size import (
    PAPER_FBETA,
    READING_END,
    READING_START,
    VariantResult,
    _spearman,
    trend_facts,
    variant_config,
    write_doc,
)
from perception.affordancenet import AffordanceNet, save_checkpoint
from perception.affordancenet.checkpoint import CheckpointError
from perception.affordancenet.config import MASK_SIZE_VARIANTS, AffordanceNetConfig, get_config
from perception.train import AFFORDANCE_BRANCH, SCHEDULES, freeze_all_but, init_weights_from, train
from tests.test_affordancenet import deconv_sizes, synthetic_samples, tiny_config

torch.set_num_threads(min(2, torch.get_num_threads()))  # 1 under pytest-xdist (conftest)

# the sizes each variant's deconvolutions pass through, worked out by hand from out = (in-1)*s - 2p + k
EXPECTED_SIZES = {
    "14": [14], "28": [28], "56": [28, 56], "112": [28, 112], "244": [30, 122, 244], "14_6conv": [14],
}


@pytest.mark.parametrize("variant", sorted(MASK_SIZE_VARIANTS))
def test_every_variant_builds_the_branch_its_name_says(variant):
    cfg = variant_config(variant)
    assert cfg.mask_size == int(variant.split("_")[0])
    head = AffordanceNet(cfg).roi_heads.affordance_head
    sizes, y = deconv_sizes(head, torch.randn(2, 256, 7, 7))
    assert sizes == EXPECTED_SIZES[variant] and sizes[-1] == cfg.mask_size
    assert y.shape == (2, cfg.num_affordances, cfg.mask_size, cfg.mask_size)
    convs = [m for m in head.body if isinstance(m, nn.Conv2d)]
    assert len(convs) == (6 if variant == "14_6conv" else len(EXPECTED_SIZES[variant]))
    if variant == "14_6conv":  # six 3x3 convolutions: deeper than AffordanceNet14, not a 1x1 shortcut
        assert all(c.kernel_size == (3, 3) for c in convs)
        plain = AffordanceNet(variant_config("14")).roi_heads.affordance_head
        assert sum(p.numel() for p in head.parameters()) > sum(p.numel() for p in plain.parameters())


def test_a_mask_size_its_deconvolutions_do_not_make_is_refused():
    with pytest.raises(ValueError, match=r"mask_deconvs .* not mask_size 56"):
        get_config("lite", mask_size=56)
    with pytest.raises(ValueError, match="unknown mask-size variant"):
        variant_config("64")


def test_nested_deconvolutions_survive_the_checkpoint_dict_and_old_dicts_get_the_original():
    cfg = variant_config("56")
    d = cfg.to_dict()
    assert d["mask_deconvs"] == [[8, 4, 2], [4, 2, 1]]  # plain lists: torch.save(weights_only=True) safe
    assert AffordanceNetConfig.from_dict(d) == cfg
    old = get_config("lite").to_dict()
    del old["mask_deconvs"]  # a checkpoint written before the field existed
    assert AffordanceNetConfig.from_dict(old).mask_deconvs == ((8, 4, 1), (8, 4, 1), (4, 2, 1))


def test_a_fresh_branch_starts_on_a_checkpoints_detector_and_only_the_branch_trains(tmp_path):
    torch.manual_seed(0)
    source = AffordanceNet(tiny_config())
    path = save_checkpoint(tmp_path / "source.pt", source)
    small = tiny_config(**MASK_SIZE_VARIANTS["28"])
    with pytest.raises(CheckpointError, match="do not fit"):  # a 28x28 branch cannot take the 244 one's weights
        init_weights_from(AffordanceNet(small), path)

    torch.manual_seed(1)
    model = AffordanceNet(small)
    branch_at_init = {k: v.clone() for k, v in model.state_dict().items() if k.startswith(AFFORDANCE_BRANCH)}
    changed = init_weights_from(model, path, fresh=(AFFORDANCE_BRANCH,))
    assert changed and all(c.endswith("(fresh)") and c.startswith(AFFORDANCE_BRANCH) for c in changed)
    src = source.state_dict()
    for k, v in model.state_dict().items():
        if k.startswith(AFFORDANCE_BRANCH):
            assert torch.equal(v, branch_at_init[k]), k  # left as the model initialised it
        else:
            assert torch.equal(v, src[k]), k  # copied

    before = {k: v.clone() for k, v in model.state_dict().items()}
    hist = train(model, synthetic_samples(4), 6, schedule=SCHEDULES["lite"].replace(warmup=1), seed=0,
                 progress=False, train_only=AFFORDANCE_BRANCH)
    assert len(hist) == 6
    moved = {k for k, v in model.state_dict().items() if not torch.equal(v, before[k])}
    assert moved and all(k.startswith(AFFORDANCE_BRANCH) for k in moved), sorted(moved)[:3]
    assert any(k.startswith(AFFORDANCE_BRANCH + "score") for k in moved)


def test_freezing_a_prefix_no_parameter_has_is_refused():
    with pytest.raises(ValueError, match="nothing would train"):
        freeze_all_but(AffordanceNet(tiny_config()), "roi_heads.no_such_branch.")
    with pytest.raises(ValueError, match="pass the checkpoint"):
        train(AffordanceNet(tiny_config()), synthetic_samples(1), 1, progress=False, fresh=(AFFORDANCE_BRANCH,))


def _result(variant: str, fbeta: float) -> VariantResult:
    return VariantResult(variant=variant, mask_size=int(variant.split("_")[0]), deconv_sizes=(14,), convs=1,
                         branch_parameters=10, iterations=5, train_seconds_per_iteration=0.5, mean_fbeta=fbeta,
                         fbeta={"grasp": fbeta}, map50=1.0, seconds_per_image=0.1, resolution_ceiling=0.9)


def test_spearman_of_orders():
    assert _spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert _spearman([1, 2, 3, 4], [40, 30, 20, 10]) == pytest.approx(-1.0)
    assert _spearman([1, 2, 3], [1, 3, 2]) == pytest.approx(0.5)


def test_trend_statements_follow_the_numbers():
    rising = [_result(v, f) for v, f in (("14", .5), ("28", .6), ("56", .7), ("112", .75), ("244", .8),
                                         ("14_6conv", .55))]
    facts = " ".join(trend_facts(rising))
    assert "never falls" in facts and "AffordanceNet244 (80.00)" in facts
    assert "+30.00 points here" in facts and f"{PAPER_FBETA['244'] - PAPER_FBETA['14']:+.2f} in the paper" in facts
    assert "+5.00 points here" in facts  # 14_6conv against 14
    assert "with the paper's: +1.00" in facts  # the paper's order exactly
    falling = [_result(v, f) for v, f in (("14", .8), ("28", .7), ("56", .6))]
    facts = " ".join(trend_facts(falling))
    assert "does not rise monotonically" in facts and "AffordanceNet14 (80.00)" in facts
    assert "with the paper's: -1.00" in facts


def test_rewriting_the_doc_keeps_the_reading(tmp_path):
    doc = tmp_path / "ablation.md"
    rows = [_result("14", 0.5), _result("244", 0.8)]
    write_doc(rows, doc, command="python -m perception.ablation_mask_size ...", split="test",
              init=tmp_path / "w.pt", plot=None)
    text = doc.read_text()
    assert "| AffordanceNet14 | 14 |" in text and "**80.00** | 73.35 | 90.00" in text
    doc.write_text(text.replace("_No reading yet._", "The trend holds, by a person."))
    write_doc(rows[::-1], doc, command="x", split="test", init=tmp_path / "w.pt", plot=None)
    text = doc.read_text()
    assert text.count(READING_START) == 1 and "The trend holds, by a person." in text
    assert text.index(READING_START) < text.index("by a person") < text.index(READING_END)
    assert np.isfinite(rows[0].mean_fbeta)


def test_the_resolution_ceiling_is_perfect_at_full_size_and_loses_thin_parts_at_14():
    """Ground truth through a map as large as the box is itself; through 14x14 a 2-pixel stripe is lost."""
    from perception.ablation_mask_size import resolution_ceiling
    from perception.dataset import Sample
    from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID

    aff = np.zeros((120, 160), np.uint8)
    inst = np.zeros((120, 160), np.uint8)
    aff[20:100, 40:112] = AFFORDANCE_ID["grasp"]
    aff[20:100, 60:62] = AFFORDANCE_ID["cut"]  # a 2-pixel-wide part in a 72-pixel box
    inst[20:100, 40:112] = 1
    sample = Sample(sample_id="s", image=np.zeros((120, 160, 3), np.uint8),
                    boxes=np.array([[40, 20, 112, 100]], np.float32), labels=np.array([OBJECT_ID["knife"]]),
                    affordance_map=aff, instance_masks=inst)
    full = resolution_ceiling([sample], 80)  # the box's own height: no information lost
    assert full["grasp"] == pytest.approx(1.0) and full["cut"] == pytest.approx(1.0, abs=0.02)
    coarse = resolution_ceiling([sample], 14)
    assert coarse["cut"] < 0.6 < coarse["grasp"]
    assert coarse["mean"] == pytest.approx((coarse["cut"] + coarse["grasp"]) / 2)
