"""The edge's three networks, one typed row each: what every room says about a model by name.

``MODEL_SPECS[ModelName.FUSION]`` holds what the exporter, the edge runtime, training,
evaluation and the benchmarks used to spell out in their own ``{"fusion": ...}`` literals:
its output vocabulary (a ``shared.vocab`` enum, model-output order), the names of its ONNX
inputs, the field of a prediction (and of a sample's metadata) its label fills, its
architecture version (``edge.model_contract``: bumped when a change breaks saved weights or
the input contract), the variant ``hrc train`` and ``hrc export`` make when none is named,
and the default batches of ``hrc eval`` and the model benchmark. What needs numpy (default
shapes, the contact normaliser) is ``edge.inference.shapes``'s; training hyper-parameters
stay in ``edge.train``. Imports nothing of ours but ``shared.vocab``, and no numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from shared.vocab import Action, ContactType, ModelName, SafetyState, labels_of

__all__ = ["MODEL_NAMES", "MODEL_SPECS", "ModelSpec", "model_spec"]


@dataclass(frozen=True)
class ModelSpec:
    """One network of the edge (module doc)."""

    name: ModelName
    #: Output classes, in model-output order (``probs[:, i]`` is ``list(vocabulary)[i]``).
    vocabulary: type[StrEnum]
    #: The ONNX graph's input names, in the order the network takes them.
    inputs: tuple[str, ...]
    #: The ``Prediction`` field this model's label fills; also the sample metadata key of its
    #: ground truth in datasets (``action``, ``safety``, ``contact``).
    field: str
    #: ``edge.model_contract``'s architecture version of the network.
    architecture_version: int
    #: The variant ``hrc train`` / ``hrc export`` make when none is named.
    default_variant: str
    #: Samples per ``hrc eval`` inference call.
    eval_batch: int
    #: Samples per call of the model benchmark (``edge.train.bench``) by default.
    bench_batch: int

    @property
    def labels(self) -> list[str]:
        """The wire labels of ``vocabulary`` in model-output order (the manifests' ``labels``)."""
        return labels_of(self.vocabulary)


MODEL_SPECS: dict[ModelName, ModelSpec] = {
    spec.name: spec
    for spec in (
        ModelSpec(
            name=ModelName.FUSION,
            vocabulary=Action,
            inputs=("rgb", "skeleton"),
            field="action",
            architecture_version=2,
            default_variant="edge",
            eval_batch=16,
            bench_batch=1,
        ),
        ModelSpec(
            name=ModelName.SAFETY,
            vocabulary=SafetyState,
            inputs=("frames",),
            field="safety",
            architecture_version=2,
            default_variant="edge",
            eval_batch=16,
            bench_batch=1,
        ),
        ModelSpec(
            name=ModelName.CONTACT,
            vocabulary=ContactType,
            inputs=("window",),
            field="contact",
            architecture_version=1,
            default_variant="edge",
            eval_batch=256,
            bench_batch=64,
        ),
    )
}

#: The model names in the order the edge loads and reports them (fusion, safety, contact).
MODEL_NAMES: tuple[str, ...] = tuple(name.value for name in MODEL_SPECS)


def model_spec(name: str) -> ModelSpec:
    """The spec of ``name`` (a ``ModelName`` or its string); ``KeyError`` names the choices."""
    try:
        return MODEL_SPECS[ModelName(name)]
    except ValueError:
        raise KeyError(f"unknown model {name!r}; expected one of {list(MODEL_NAMES)}") from None
