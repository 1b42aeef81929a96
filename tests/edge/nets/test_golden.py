"""Golden outputs: each network and variant, built from torch seed 0 and fed a fixed input,
gives the logits recorded here. A change that alters what a network computes from the same
weights (layers, their order, initialisation, in-graph normalisation) fails this test; it
must come with a new architecture version in ``edge/model_contract.py`` (saved checkpoints
and exported models of the old version are then refused) and newly recorded numbers.

Recorded with torch 2.13.0 on CPU. Tolerance: every logit within 1e-4 of the largest
absolute logit of its row (float32 kernels differ slightly between CPUs and thread counts).
The ``full`` fusion and safety networks take seconds: marked slow, still run by ``make test``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from edge.model_contract import ARCHITECTURE_VERSIONS
from edge.nets.registry import net_spec

RTOL_OF_MAX = 1e-4

#: (network, variant) -> (architecture version, the 5 logits of the fixed input).
GOLDEN: dict[tuple[str, str], tuple[int, list[float]]] = {
    ("contact", "edge"): (1, [0.1050531, -0.09726831, -0.06647852, -0.03023747, -0.04951878]),
    ("contact", "full"): (1, [0.1050531, -0.09726831, -0.06647852, -0.03023747, -0.04951878]),
    ("contact", "tiny"): (1, [0.2193494, -0.09973202, 0.1952068, -0.01673685, 0.1766018]),
    ("contact", "w100"): (1, [-0.01448199, -0.1395175, -0.02711817, -0.04610344, 0.07353533]),
    ("contact", "w300"): (1, [-0.05638274, -0.08365442, 0.1239823, 0.00529487, 0.0281928]),
    ("fusion", "edge"): (2, [0.191217, 0.0576077, 0.08828148, -0.03208859, 0.07427002]),
    ("fusion", "full"): (2, [0.01010517, -0.03474597, -0.002093863, 0.02838196, -0.03462857]),
    ("fusion", "tiny"): (2, [0.1185205, -0.002016678, 0.1005625, 0.06525191, 0.08591466]),
    ("safety", "edge"): (2, [-0.008433042, -0.06124079, 0.06539604, -0.04617533, 0.01522938]),
    ("safety", "full"): (2, [0.02434338, -0.026721, 0.04811667, 0.03809562, 0.04342565]),
    ("safety", "tiny"): (2, [0.0953151, 0.0655694, 0.06807306, -0.1436251, -0.1030358]),
}

SLOW = {("fusion", "full"), ("safety", "full")}


def fixed_input(name: str, variant: str) -> dict[str, torch.Tensor]:
    """One sample per input, from torch generator seed 1234: uint8 pixels for image inputs,
    standard normal float32 otherwise (shapes and dtypes as the network takes them)."""
    gen = torch.Generator().manual_seed(1234)
    out = {}
    for key, example in net_spec(name, variant).example_inputs(batch=1).items():
        if example.dtype == torch.uint8:
            out[key] = torch.randint(0, 256, example.shape, generator=gen, dtype=torch.uint8)
        else:
            out[key] = torch.randn(example.shape, generator=gen)
    return out


def golden_logits(name: str, variant: str) -> list[float]:
    """The logits of the seed-0 network on ``fixed_input``."""
    spec = net_spec(name, variant)
    model = spec.build_seeded(0)
    inputs = fixed_input(name, variant)
    with torch.inference_mode():
        if name == "fusion":
            logits, _ = model(**inputs)
        else:
            logits = model.logits(*(inputs[k] for k in spec.input_names))
    return [float(v) for v in logits[0]]


def _cases() -> list:
    from edge.nets.registry import MODELS

    return [
        pytest.param(n, v, marks=[pytest.mark.slow] if (n, v) in SLOW else [], id=f"{n}-{v}")
        for n in sorted(MODELS)
        for v in sorted(MODELS[n].load().VARIANTS)
    ]


@pytest.mark.parametrize(("name", "variant"), _cases())
def test_the_seed_0_network_gives_its_recorded_logits(name: str, variant: str) -> None:
    assert (name, variant) in GOLDEN, f"no golden output recorded for {name}/{variant}"
    version, want = GOLDEN[(name, variant)]
    assert version == ARCHITECTURE_VERSIONS[name], (
        f"{name}'s architecture version is {ARCHITECTURE_VERSIONS[name]}, the golden output "
        f"was recorded at version {version}: record the new version's output"
    )
    got = np.asarray(golden_logits(name, variant))
    tolerance = RTOL_OF_MAX * float(np.abs(want).max())
    assert np.abs(got - np.asarray(want)).max() <= tolerance, (
        f"{name}/{variant} computes other logits from the same seed and input: {got.tolist()} "
        f"instead of {want}. If the architecture changed on purpose, bump its version in "
        "edge/model_contract.py and record the new output."
    )
