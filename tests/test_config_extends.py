"""A config that extends a base: deep-merged over the base's resolved contents, so that a variant shows only
what it changes; a missing base and a cycle are errors naming the files; the committed variants change
something at every key they give."""

from __future__ import annotations

from pathlib import Path

import pytest

from ewip_bullet.schema import MAX_EXTENDS_DEPTH, load_yaml_file
from ewip_bullet.training.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "train" / "configs"
COMMITTED = sorted(CONFIGS.rglob("*.yaml"))


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_a_variant_is_its_base_with_its_keys_deep_merged_over(tmp_path):
    base = "ppo:\n  n_envs: 8\n  env_kwargs: {control_dt: 0.01, saturate_cost: true}\n  wrappers: [{push: {}}]\n"
    variant = ("extends: base.yaml\nppo:\n  n_envs: 16\n  env_kwargs: {saturate_cost: false}\n"
               "  wrappers: [{reference_sampler: {}}]\n")
    _write(tmp_path, "base.yaml", base)
    got = load_yaml_file(_write(tmp_path, "variant.yaml", variant), extends=True)
    # Mappings merge key by key; a list (or any other value) replaces the base's whole.
    assert got == {"ppo": {"n_envs": 16, "env_kwargs": {"control_dt": 0.01, "saturate_cost": False},
                           "wrappers": [{"reference_sampler": {}}]}}


def test_a_chain_of_bases_resolves_and_paths_are_relative_to_each_file(tmp_path):
    _write(tmp_path, "a.yaml", "ddpg: {gamma: 0.9, tau: 0.01, n_envs: 1}\n")
    _write(tmp_path, "sub/b.yaml", "extends: ../a.yaml\nddpg: {tau: 0.02}\n")
    c = _write(tmp_path, "sub/deeper/c.yaml", "extends: ../b.yaml\nddpg: {n_envs: 4}\n")
    assert load_yaml_file(c, extends=True) == {"ddpg": {"gamma": 0.9, "tau": 0.02, "n_envs": 4}}


def test_without_extends_the_key_is_plain_data(tmp_path):
    path = _write(tmp_path, "x.yaml", "extends: nothing.yaml\nppo: {}\n")
    assert load_yaml_file(path) == {"extends": "nothing.yaml", "ppo": {}}


def test_a_missing_base_names_it_and_the_file_that_extends_it(tmp_path):
    variant = _write(tmp_path, "variant.yaml", "extends: gone.yaml\nppo: {n_envs: 2}\n")
    with pytest.raises(ValueError, match=rf"{variant}: its base {tmp_path / 'gone.yaml'} \(extends\) is not found"):
        load_yaml_file(variant, extends=True)
    with pytest.raises(ConfigError, match="gone.yaml"):
        load_config(variant)


def test_a_cycle_of_bases_is_refused_naming_it(tmp_path):
    _write(tmp_path, "a.yaml", "extends: b.yaml\nppo: {n_envs: 1}\n")
    b = _write(tmp_path, "b.yaml", "extends: a.yaml\nppo: {n_envs: 2}\n")
    with pytest.raises(ValueError, match=r"the bases make a cycle \(b.yaml -> a.yaml -> b.yaml\)"):
        load_yaml_file(b, extends=True)
    self_loop = _write(tmp_path, "self.yaml", "extends: self.yaml\nppo: {}\n")
    with pytest.raises(ConfigError, match=r"cycle \(self.yaml -> self.yaml\)"):
        load_config(self_loop)


def test_a_chain_too_long_and_a_bad_extends_value_are_refused(tmp_path):
    _write(tmp_path, "c0.yaml", "ppo: {n_envs: 1}\n")
    for i in range(1, MAX_EXTENDS_DEPTH + 2):
        last = _write(tmp_path, f"c{i}.yaml", f"extends: c{i - 1}.yaml\nppo: {{n_envs: {i}}}\n")
    with pytest.raises(ValueError, match=f"over {MAX_EXTENDS_DEPTH} bases in one chain"):
        load_yaml_file(last, extends=True)
    bad = _write(tmp_path, "bad.yaml", "extends: [a.yaml]\nppo: {}\n")
    with pytest.raises(ValueError, match=r"extends must name a base file \(a string\), got \['a.yaml'\]"):
        load_yaml_file(bad, extends=True)
    _write(tmp_path, "list.yaml", "- 1\n- 2\n")
    with pytest.raises(ValueError, match="the base .*list.yaml is not a mapping"):
        load_yaml_file(_write(tmp_path, "on_list.yaml", "extends: list.yaml\nppo: {}\n"), extends=True)


def test_a_base_with_a_key_given_twice_is_refused_naming_the_base(tmp_path):
    _write(tmp_path, "base.yaml", "ppo: {gamma: 0.9, gamma: 0.8}\n")
    variant = _write(tmp_path, "v.yaml", "extends: base.yaml\nppo: {}\n")
    with pytest.raises(ValueError, match=r"base.yaml: key 'gamma' appears twice"):
        load_yaml_file(variant, extends=True)


def test_the_recorded_config_is_the_resolved_one():
    """What a run folder records (``config.yaml``, run.json's ``config``: ``TrainConfig.to_dict``) is the
    resolved config, without ``extends``: a run can be repeated from its folder alone."""
    cfg = load_config(CONFIGS / "ppo_tuned_fast.yaml")
    resolved = load_yaml_file(CONFIGS / "ppo_tuned_fast.yaml", extends=True)
    assert cfg.to_dict() == resolved and "extends" not in cfg.to_dict()
    assert resolved["ppo"]["env_id"] == "EWIP-v0" and resolved["ppo"]["learner"] == "jax"


@pytest.mark.parametrize("path", [p for p in COMMITTED if "extends:" in p.read_text()],
                         ids=lambda p: str(p.relative_to(CONFIGS)))
def test_a_committed_variant_gives_only_what_it_changes(path):
    """Every key a committed variant gives differs from its base's (a copy of the base's value would hide
    which settings the variant is about), and the base is a config of the same algorithm."""
    raw = load_yaml_file(path)
    base_path = (path.parent / raw.pop("extends")).resolve()
    base = load_yaml_file(base_path, extends=True)
    assert list(raw) == list(base), f"{path.name} and its base {base_path.name} train different algorithms"
    (algo, body), = raw.items()
    same = [k for k, v in body.items() if base[algo].get(k) == v]
    assert not same, f"{path.name} repeats its base's {same}"
