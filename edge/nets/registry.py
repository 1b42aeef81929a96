"""The networks the edge runs: model name -> defining module and output vocabulary.

Each network module has the same interface: a pydantic config class, ``VARIANTS`` (variant
name -> config), ``build(config) -> nn.Module`` (eval mode), ``example_inputs(config, batch)``
(input name -> tensor), ``INPUT_NAMES``, ``OUTPUT_NAMES``, ``preprocessing(config) -> dict``
and ``ARCHITECTURE_VERSION`` (``edge.model_contract``). Modules are imported only when asked
for, so a network that is missing or broken affects only the commands that use it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from enum import StrEnum
from types import ModuleType
from typing import Any

from edge.errors import ConfigError
from shared.model_specs import MODEL_SPECS
from shared.vocab import labels_of

__all__ = ["MODELS", "ModelEntry", "NetSpec", "get", "net_spec"]


@dataclass(frozen=True)
class ModelEntry:
    name: str
    module: str
    vocabulary: type[StrEnum]

    @property
    def labels(self) -> list[str]:
        return labels_of(self.vocabulary)

    def load(self) -> ModuleType:
        try:
            return importlib.import_module(self.module)
        except ImportError as exc:
            raise ConfigError(
                f"model {self.name!r}: cannot import {self.module} ({exc}); is the network "
                "written and the train extra (torch) installed?"
            ) from exc


#: One entry per ``shared.model_specs`` row: the network lives in ``edge.nets.<name>``.
MODELS: dict[str, ModelEntry] = {
    name.value: ModelEntry(name.value, f"edge.nets.{name.value}", spec.vocabulary)
    for name, spec in MODEL_SPECS.items()
}


def get(name: str) -> ModelEntry:
    try:
        return MODELS[name]
    except KeyError:
        raise ConfigError(f"unknown model {name!r}; expected one of {sorted(MODELS)}") from None


@dataclass(frozen=True)
class NetSpec:
    """One variant of one network, resolved: what export and bench need."""

    entry: ModelEntry
    variant: str
    module: ModuleType
    config: Any

    @property
    def name(self) -> str:
        return self.entry.name

    @property
    def architecture_version(self) -> int:
        return int(self.module.ARCHITECTURE_VERSION)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(self.module.INPUT_NAMES)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.module.OUTPUT_NAMES)

    def build(self) -> Any:
        return self.module.build(self.config)

    def build_seeded(self, seed: int = 0) -> Any:
        """The network with the random initialisation of torch seed ``seed`` (eval mode),
        without disturbing the caller's random state: what an untrained export holds."""
        import torch

        with torch.random.fork_rng():
            torch.manual_seed(seed)
            return self.build().eval()

    def example_inputs(self, batch: int = 1) -> dict[str, Any]:
        return self.module.example_inputs(self.config, batch=batch)

    def preprocessing(self) -> dict[str, Any]:
        return dict(self.module.preprocessing(self.config))


def net_spec(name: str, variant: str) -> NetSpec:
    """Resolve ``name``/``variant``; ConfigError when either is unknown."""
    entry = get(name)
    module = entry.load()
    variants = module.VARIANTS
    if variant not in variants:
        raise ConfigError(
            f"model {name!r} has no variant {variant!r}; expected one of {sorted(variants)}"
        )
    return NetSpec(entry=entry, variant=variant, module=module, config=variants[variant])
