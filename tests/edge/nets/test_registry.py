"""The model registry: names, vocabularies and variant lookup."""

from __future__ import annotations

import pytest

from edge.errors import ConfigError
from edge.model_contract import ARCHITECTURE_VERSIONS
from edge.nets.registry import MODELS, net_spec
from shared.vocab import Action, ContactType, SafetyState


def test_each_model_is_labelled_with_its_vocabulary_in_enum_order():
    assert MODELS["fusion"].labels == [a.value for a in Action]
    assert MODELS["safety"].labels == [s.value for s in SafetyState]
    assert MODELS["contact"].labels == [c.value for c in ContactType]


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_model_module_has_the_shared_interface(name):
    spec = net_spec(name, "tiny")
    inputs = spec.example_inputs(batch=2)
    assert tuple(inputs) == spec.input_names
    assert "probs" in spec.output_names
    assert isinstance(spec.preprocessing(), dict)
    assert spec.architecture_version == ARCHITECTURE_VERSIONS[name]


def test_unknown_model_is_refused_with_the_known_names():
    with pytest.raises(ConfigError, match=r"unknown model 'pose'.*contact"):
        net_spec("pose", "tiny")


def test_unknown_variant_is_refused_with_the_model_s_variants():
    with pytest.raises(ConfigError, match=r"no variant 'huge'.*w100"):
        net_spec("contact", "huge")
