"""The model repository: NAME/VARIANT/ folders, repository.json's defaults, the variant check,
``--variant`` picks, and the old flat layout refused and converted."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from edge.errors import ConfigError, ManifestError
from edge.inference.models import ModelSet
from edge.inference.repository import Repository, convert_flat, parse_variants, set_default
from hrc.cli import main
from shared.model_specs import MODEL_NAMES
from tests.edge.support.onnx_models import mark_trained, write_model_dir

SETTINGS = {"frames": 15, "skeleton_frames": 50, "contact_window": 200}


def _flat(tmp_path: Path) -> Path:
    """A directory as the old ``hrc export``/``hrc train`` wrote one: ``NAME.onnx`` +
    ``NAME.json`` (naming ``NAME.onnx``), ``NAME.int8.*``, ``NAME.pt``, ``NAME.log.jsonl``,
    ``NAME.metrics.json``."""
    new = write_model_dir(tmp_path / "new")
    flat = tmp_path / "flat"
    flat.mkdir()
    for name in MODEL_NAMES:
        folder = new / name / "test"
        for precision, suffix in (("fp32", ""), ("int8", ".int8")):
            shutil.copy(folder / "model.onnx", flat / f"{name}{suffix}.onnx")
            manifest = json.loads((folder / "model.json").read_text())
            manifest.update(onnx_file=f"{name}{suffix}.onnx", precision=precision)
            (flat / f"{name}{suffix}.json").write_text(json.dumps(manifest, indent=2))
        (flat / f"{name}.pt").write_bytes(b"checkpoint")
        (flat / f"{name}.log.jsonl").write_text('{"epoch": 1}\n')
        (flat / f"{name}.metrics.json").write_text("{}\n")
    return flat


def test_the_old_flat_layout_is_refused_with_the_command_that_converts_it(tmp_path):
    flat = _flat(tmp_path)
    with pytest.raises(ConfigError, match=f"old flat model layout .*hrc models convert {flat}"):
        ModelSet.load(flat, **SETTINGS)


def test_hrc_models_convert_moves_every_file_and_names_the_defaults(tmp_path, capsys):
    flat = _flat(tmp_path)
    before = (flat / "fusion.json").read_text()
    assert main(["models", "convert", str(flat)]) == 0
    assert "fusion=test, safety=test, contact=test" in capsys.readouterr().out
    files = {p.relative_to(flat).as_posix() for p in flat.rglob("*") if p.is_file()}
    names = ("model.onnx", "model.json", "model.int8.onnx", "model.int8.json", "model.pt")
    names += ("log.jsonl", "metrics.json")
    assert files == {f"{n}/test/{f}" for n in MODEL_NAMES for f in names} | {"repository.json"}
    after = (flat / "fusion/test/model.json").read_text()
    assert after == before.replace('"onnx_file": "fusion.onnx"', '"onnx_file": "model.onnx"')
    assert ModelSet.load(flat, **SETTINGS).describe()["fusion"].startswith("test ")
    assert ModelSet.load(flat, precision="int8", **SETTINGS).fusion.manifest.precision == "int8"
    with pytest.raises(ConfigError, match="no flat model files"):
        convert_flat(flat)  # once is enough


def test_convert_refuses_files_without_a_manifest_before_moving_anything(tmp_path):
    flat = _flat(tmp_path)
    (flat / "safety.json").unlink()
    (flat / "safety.int8.json").unlink()
    assert main(["models", "convert", str(flat)]) == 1
    assert (flat / "fusion.onnx").is_file() and not (flat / "fusion").exists()


def test_a_manifest_in_another_variant_s_folder_is_refused(tmp_path):
    directory = write_model_dir(tmp_path / "m")
    (directory / "fusion" / "test").rename(directory / "fusion" / "edge")
    set_default(directory, "fusion", "edge", replace=True)
    with pytest.raises(
        ManifestError, match="manifest is fusion/test but its folder is fusion/edge"
    ):
        ModelSet.load(directory, **SETTINGS)


def test_the_repository_file_picks_the_variant_and_variants_override_it(tmp_path):
    directory = write_model_dir(tmp_path / "m")
    other = directory / "contact" / "other"
    shutil.copytree(directory / "contact" / "test", other)
    manifest = json.loads((other / "model.json").read_text())
    (other / "model.json").write_text(json.dumps({**manifest, "variant": "other"}))
    assert Repository.open(directory).variants("contact") == ["other", "test"]
    assert ModelSet.load(directory, **SETTINGS).describe()["contact"].startswith("test ")
    picked = ModelSet.load(directory, variants=["contact=other"], **SETTINGS)
    assert picked.describe()["contact"].startswith("other ")
    with pytest.raises(ConfigError, match=r"has no contact/nope/model\.json .*other, test"):
        ModelSet.load(directory, variants={"contact": "nope"}, **SETTINGS)


def test_a_directory_without_a_repository_file_is_not_a_repository(tmp_path):
    directory = write_model_dir(tmp_path / "m")
    (directory / "repository.json").unlink()
    with pytest.raises(ConfigError, match=r"not a model repository: it has no repository\.json"):
        ModelSet.load(directory, **SETTINGS)
    with pytest.raises(ConfigError, match="does not exist"):
        ModelSet.load(tmp_path / "nowhere", **SETTINGS)


def test_variant_items_are_name_equals_variant():
    assert parse_variants(["safety=edge", "fusion=tiny"]) == {"safety": "edge", "fusion": "tiny"}
    for bad in (["daily=edge"], ["safety"], ["safety="]):
        with pytest.raises(ConfigError, match="NAME=VARIANT"):
            parse_variants(bad)


def test_hrc_models_list_shows_each_variant_and_marks_the_default(tmp_path, capsys):
    directory = mark_trained(write_model_dir(tmp_path / "m"))
    assert main(["models", "list", str(directory)]) == 0
    out = capsys.readouterr().out
    assert "* fusion/test: fp32, arch v2, trained" in out
    assert "* contact/test: fp32, arch v1, trained" in out


def test_the_shipped_models_are_a_repository_of_trained_defaults():
    root = Path(__file__).resolve().parents[3] / "models"
    repository = Repository.open(root)
    assert repository.defaults == {"fusion": "edge", "safety": "tiny", "contact": "edge"}
    for name, variant in repository.defaults.items():
        for precision in ("fp32", "int8"):
            manifest = repository.manifest(name, precision)  # sha256 and folder checked
            assert (manifest.name, manifest.variant, manifest.trained) == (name, variant, True)
    assert not list(root.glob("*.onnx")) and not list(root.glob("*.pt"))


def test_hrc_eval_loads_the_models_the_repository_names_or_variants_pick(tmp_path):
    from edge.evaluation.run import _load

    directory = write_model_dir(tmp_path / "m")
    only_contact = {"format": 1, "default": {"contact": "test"}}
    (directory / "repository.json").write_text(json.dumps(only_contact))
    assert set(_load(directory)) == {"contact"}
    assert set(_load(directory, {"fusion": "test"})) == {"fusion", "contact"}
    shutil.rmtree(directory / "contact")
    with pytest.raises(ConfigError, match="has no contact/test/model"):
        _load(directory)  # named in repository.json but missing: said, not skipped
