"""The fusion network's interface, variants and wiring (P1 fig. 1)."""

from __future__ import annotations

import pydantic
import pytest
import torch

from edge.errors import NetError
from edge.nets.fusion import (
    INPUT_NAMES,
    OUTPUT_NAMES,
    VARIANTS,
    FusionConfig,
    build,
    example_inputs,
    preprocessing,
)
from shared.vocab import Action

FAST = ("tiny", "edge")


def _model(variant: str) -> torch.nn.Module:
    torch.manual_seed(0)
    return build(VARIANTS[variant])


def test_the_three_variants_exist_and_full_has_the_papers_sizes():
    assert set(VARIANTS) == {"full", "edge", "tiny"}
    full = VARIANTS["full"]
    assert (full.rgb_frames, full.height, full.width) == (15, 224, 112)
    assert full.height == 2 * full.width  # the alpha = 2 person crop
    assert (full.skeleton_frames, full.persons) == (50, 2)
    assert full.stem_width == 64
    assert full.stage_depths == (3, 4, 6, 3)
    assert full.stage_widths == (256, 512, 1024, 2048)
    assert full.visual_temporal_kernel == 3
    assert full.gcn_temporal_kernel == 9
    assert len(full.gcn_widths) == 9
    assert full.attention_lambda == 0.5
    assert full.num_classes == len(Action) == 5


def test_every_variant_keeps_the_alpha_two_crop():
    for config in VARIANTS.values():
        assert config.height == 2 * config.width


def test_visual_stream_has_temporal_stride_one():
    model = _model("tiny")
    x = example_inputs(VARIANTS["tiny"])["rgb"]
    with torch.no_grad():
        feats = model.visual.features(model.pixels(x))
    assert feats.shape[2] == VARIANTS["tiny"].rgb_frames


@pytest.mark.parametrize("variant", FAST)
def test_forward_gives_logits_and_their_softmax_per_sample(variant):
    config = VARIANTS[variant]
    model = _model(variant)
    inputs = example_inputs(config, batch=2)
    with torch.no_grad():
        logits, probs = model(**inputs)
    assert logits.shape == probs.shape == (2, len(Action))
    assert torch.allclose(probs, torch.softmax(logits, dim=1))
    assert torch.allclose(probs.sum(dim=1), torch.ones(2))


@pytest.mark.slow
def test_full_variant_runs_one_clip():
    model = _model("full")
    with torch.no_grad():
        logits, probs = model(**example_inputs(VARIANTS["full"]))
    assert logits.shape == probs.shape == (1, 5)
    assert torch.isfinite(logits).all()


def test_late_fusion_adds_the_two_streams_logits():
    model = _model("tiny")
    seen = {}
    model.visual.fc.register_forward_hook(lambda m, i, o: seen.__setitem__("visual", o))
    model.skeleton.fc.register_forward_hook(lambda m, i, o: seen.__setitem__("skeleton", o))
    with torch.no_grad():
        logits, _ = model(**example_inputs(VARIANTS["tiny"], batch=2))
    assert torch.allclose(logits, seen["visual"] + seen["skeleton"])


def test_attention_joins_res4_with_person_groups_of_unit_6_and_res5_with_unit_9():
    config = VARIANTS["tiny"]
    model = _model("tiny")
    seen = {}

    def keep(name):
        return lambda m, args, out: seen.__setitem__(name, [a.shape for a in args])

    model.attention4.register_forward_hook(keep("a4"))
    model.attention5.register_forward_hook(keep("a5"))
    with torch.no_grad():
        model(**example_inputs(config, batch=2))
    visual4, skeleton6 = seen["a4"]
    assert visual4[:2] == (2, config.stage_widths[2])
    assert skeleton6[:3] == (2, config.gcn_widths[5], config.persons)  # persons not yet maxed
    visual5, skeleton9 = seen["a5"]
    assert visual5[:2] == (2, config.stage_widths[3])
    assert skeleton9 == (2, config.gcn_widths[8], 3, 25)  # 12 frames / 2 / 2, rounded up


def test_the_skeleton_reaches_the_visual_streams_logits_through_the_attention():
    config = VARIANTS["tiny"]
    model = _model("tiny")
    seen = []
    model.visual.fc.register_forward_hook(lambda m, i, o: seen.append(o))
    inputs = example_inputs(config)
    with torch.no_grad():
        model(**inputs)
        model(rgb=inputs["rgb"], skeleton=inputs["skeleton"] * 3.0)
    assert not torch.allclose(seen[0], seen[1])


def test_swapping_the_two_persons_changes_nothing():
    model = _model("tiny")
    inputs = example_inputs(VARIANTS["tiny"], batch=2)
    with torch.no_grad():
        a = model(**inputs)
        b = model(rgb=inputs["rgb"], skeleton=inputs["skeleton"].flip(-1))
    for x, y in zip(a, b, strict=True):
        assert torch.allclose(x, y, atol=1e-6)


def test_samples_in_a_batch_do_not_mix():
    model = _model("tiny")
    inputs = example_inputs(VARIANTS["tiny"], batch=3)
    with torch.no_grad():
        together, _ = model(**inputs)
        alone = torch.cat(
            [model(**{k: v[i : i + 1] for k, v in inputs.items()})[0] for i in range(3)]
        )
    assert torch.allclose(together, alone, atol=1e-5)


def test_inputs_of_the_wrong_shape_are_refused_with_what_was_expected():
    model = _model("tiny")
    inputs = example_inputs(VARIANTS["tiny"])
    with pytest.raises(NetError, match=r"rgb: got .*\[1, 3, 4, 32, 64\], expected .*3, 4, 64, 32"):
        model(rgb=inputs["rgb"].transpose(3, 4), skeleton=inputs["skeleton"])
    with pytest.raises(NetError, match=r"skeleton: got .*expected .*3, 12, 25, 2"):
        model(rgb=inputs["rgb"], skeleton=inputs["skeleton"][..., :1])


def test_example_inputs_are_keyed_by_the_onnx_names_and_shaped_by_the_config():
    assert INPUT_NAMES == ("rgb", "skeleton")
    assert OUTPUT_NAMES == ("logits", "probs")
    config = VARIANTS["edge"]
    inputs = example_inputs(config, batch=3)
    assert tuple(inputs) == INPUT_NAMES
    assert inputs["rgb"].shape == (3, 3, config.rgb_frames, config.height, config.width)
    assert inputs["skeleton"].shape == (3, 3, config.skeleton_frames, 25, config.persons)
    assert inputs["rgb"].dtype == torch.uint8  # pixels: the graph normalises them
    assert inputs["skeleton"].dtype == torch.float32
    with pytest.raises(NetError, match=r"batch"):
        example_inputs(config, batch=0)


def test_preprocessing_states_what_the_feeder_must_produce():
    pre = preprocessing(VARIANTS["full"])
    assert pre["rgb_frames"] == 15
    assert (pre["height"], pre["width"]) == (224, 112)
    assert pre["crop_alpha"] == 2
    assert pre["skeleton_frames"] == 50 and pre["persons"] == 2
    assert pre["skeleton_normalisation"] == "ntu_spine_mid_first_frame"
    assert pre["sampler"] == "algorithm1_design5"
    assert pre["rgb_dtype"] == "uint8" and pre["rgb_normalisation"] == "in_graph"
    assert pre["rgb_mean"] == [0.485, 0.456, 0.406] and pre["rgb_std"] == [0.229, 0.224, 0.225]


def test_the_graph_normalises_uint8_pixels_with_the_configs_mean_and_std():
    model = _model("tiny")
    pixels = torch.tensor([0, 51, 255], dtype=torch.uint8).reshape(1, 3, 1, 1, 1)
    out = model.pixels(pixels).flatten()
    want = [(0 - 0.485) / 0.229, (0.2 - 0.456) / 0.224, (1.0 - 0.406) / 0.225]
    assert torch.allclose(out, torch.tensor(want), atol=1e-5)
    with pytest.raises(NetError, match="expected uint8"):
        model.pixels(pixels.float())


def test_build_returns_an_eval_mode_network():
    # Dropout off: two runs on the same input agree.
    model = _model("tiny")
    inputs = example_inputs(VARIANTS["tiny"])
    with torch.no_grad():
        assert torch.equal(model(**inputs)[0], model(**inputs)[0])


def _with(**changes) -> dict:
    return {**VARIANTS["tiny"].model_dump(), **changes}


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (dict(num_classes=4), "num_classes"),
        (dict(gcn_widths=(8,) * 8), "nine ST-GCN layers"),
        (dict(gcn_temporal_kernel=8), "must be odd"),
        (dict(stage_widths=(16, 32, 64, 130)), "multiples of 4"),
        (dict(width=16), "width"),
        (dict(attention_lambda=1.5), "attention_lambda"),
        (dict(colour="red"), "colour"),
    ],
)
def test_inconsistent_configs_are_refused(changes, message):
    with pytest.raises(pydantic.ValidationError, match=message):
        FusionConfig(**_with(**changes))


def test_configs_are_frozen():
    with pytest.raises(pydantic.ValidationError):
        VARIANTS["tiny"].rgb_frames = 3
