"""Checkpoints carry their network, variant and architecture version and load nowhere else."""

from __future__ import annotations

import pytest
import torch

from edge.errors import NetError
from edge.nets.checkpoint import load_checkpoint, save_checkpoint
from edge.nets.registry import net_spec


def _trained_looking(spec) -> torch.nn.Module:
    model = spec.build_seeded(0)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.5)  # not the seed-0 initialisation any more
    return model


def test_a_checkpoint_loads_its_weights_back_with_its_training_info(tmp_path):
    spec = net_spec("contact", "tiny")
    saved = _trained_looking(spec)
    path = save_checkpoint(tmp_path / "c.pt", saved, spec, {"data": "d", "epochs": 2})
    fresh = spec.build_seeded(1)
    info = load_checkpoint(path, fresh, spec)
    assert (info.name, info.variant, info.version) == ("contact", "tiny", spec.architecture_version)
    assert info.training == {"data": "d", "epochs": 2}
    for a, b in zip(saved.state_dict().values(), fresh.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert not (tmp_path / "c.pt.tmp").exists()


def test_a_checkpoint_of_another_architecture_version_is_refused_naming_both(tmp_path):
    spec = net_spec("safety", "tiny")
    path = save_checkpoint(tmp_path / "s.pt", spec.build_seeded(0), spec)
    blob = torch.load(path, weights_only=True)
    blob["architecture"]["version"] = spec.architecture_version - 1
    torch.save(blob, path)
    with pytest.raises(NetError) as info:
        load_checkpoint(path, spec.build_seeded(0), spec)
    v = spec.architecture_version
    assert f"holds safety/tiny architecture v{v - 1}, this code builds safety/tiny " in str(
        info.value
    )
    assert f"architecture v{v}" in str(info.value)


def test_a_checkpoint_of_another_network_or_variant_is_refused(tmp_path):
    fusion = net_spec("fusion", "tiny")
    path = save_checkpoint(tmp_path / "f.pt", fusion.build_seeded(0), fusion)
    contact = net_spec("contact", "tiny")
    with pytest.raises(NetError, match=r"holds fusion/tiny .* builds contact/tiny"):
        load_checkpoint(path, contact.build_seeded(0), contact)


def test_a_bare_state_dict_or_an_unreadable_file_is_refused(tmp_path):
    spec = net_spec("contact", "tiny")
    torch.save(spec.build_seeded(0).state_dict(), tmp_path / "bare.pt")
    with pytest.raises(NetError, match="not a checkpoint with an architecture header"):
        load_checkpoint(tmp_path / "bare.pt", spec.build_seeded(0), spec)
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(NetError, match="cannot read checkpoint"):
        load_checkpoint(tmp_path / "junk.pt", spec.build_seeded(0), spec)
