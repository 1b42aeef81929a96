"""requirements.lock: every package hash-checked, torch the CPU wheel, and every requirement
of pyproject.toml locked at a version it allows."""

from __future__ import annotations

from packaging.requirements import Requirement

from tests.deploy.files import read_lock, read_pyproject


def test_every_locked_package_has_hashes_and_torch_is_the_cpu_wheel():
    lock = read_lock()
    assert all(entry["hashes"] for entry in lock.values())
    assert lock["torch"]["version"] == "2.13.0+cpu"
    assert not [n for n in lock if n.startswith(("nvidia-", "triton"))]


def test_every_requirement_of_pyproject_is_locked_at_a_version_it_allows():
    project = read_pyproject()["project"]
    lock = read_lock()
    groups = dict(project["optional-dependencies"], base=project["dependencies"])
    groups.pop("kinect")  # needs a native SDK these machines lack; never locked
    for group, requirements in groups.items():
        for text in requirements:
            requirement = Requirement(text)
            if requirement.name == "hrc":
                continue
            entry = lock.get(requirement.name.lower())
            assert entry, f"{group}: {requirement.name} is not in requirements.lock"
            assert requirement.specifier.contains(entry["version"], prereleases=True), (
                f"{group}: {text} but the lock has {entry['version']}"
            )
