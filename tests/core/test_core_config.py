"""Configs: each default is written once (the packaged YAML), dotted paths in every error,
dotted overrides."""

from __future__ import annotations

import dataclasses

import pytest

import er_core.chg.config
import er_core.evidence
import er_core.pipeline
import er_core.sage.config
import er_core.sim.config
import er_core.tracker
import er_env.config
from er_core.config import (
    ConfigError,
    Defaults,
    from_mapping,
    load_yaml,
    packaged,
    section_of,
    set_dotted,
    to_mapping,
)

MODULES = (er_core.sage.config, er_core.chg.config, er_core.pipeline, er_core.tracker,
           er_core.evidence, er_core.sim.config, er_env.config)  # fmt: skip
STAGE_CONFIGS = sorted(
    {c for m in MODULES for c in vars(m).values()
     if isinstance(c, type) and issubclass(c, Defaults) and c is not Defaults},
    key=lambda c: c.__name__,
)  # fmt: skip


def test_every_stage_config_is_found():
    names = {c.__name__ for c in STAGE_CONFIGS}
    assert {"SageConfig", "PipelineConfig", "TrackerConfig", "IntegrationConfig", "ChgConfig",
            "ScenarioConfig", "EnvConfig", "DetectorConfig"} <= names  # fmt: skip
    assert len(names) == 27


@pytest.mark.parametrize("cls", STAGE_CONFIGS, ids=lambda c: c.__name__)
def test_defaults_live_in_the_packaged_yaml_only(cls):
    for f in dataclasses.fields(cls):
        assert f.default is dataclasses.MISSING, f"{cls.__name__}.{f.name} has a default"
        assert f.default_factory is dataclasses.MISSING, f"{cls.__name__}.{f.name}"
    package, resource, section = cls.DEFAULTS
    data = load_yaml(packaged(package, *resource.split("/")))
    if section:
        data = section_of(data, section, resource)
    assert to_mapping(cls.default()) == data  # every key of the section, nothing else
    assert cls.default() is cls.default()  # read once


def test_dotted_overrides_set_nested_keys_and_refuse_unknown_ones():
    data = {"pipeline": {"threshold": None, "tracker": {"freq_tol": 0.03}}, "sage": {}}
    out = set_dotted(data, {"pipeline.tracker.freq_tol": 0.05, "pipeline.threshold": 1.2}, "x")
    assert out == {"pipeline": {"threshold": 1.2, "tracker": {"freq_tol": 0.05}}, "sage": {}}
    assert data["pipeline"]["tracker"]["freq_tol"] == 0.03  # the input is left as it was
    with pytest.raises(
        ConfigError,
        match=r"^scan\.detector\.overrides\.pipeline\.tracker\."
        r"freq_tl: unknown key 'pipeline.tracker.freq_tl' \(valid: freq_tol\)$",
    ):
        set_dotted(data, {"pipeline.tracker.freq_tl": 0.05}, "scan.detector.overrides")


def test_env_detector_overrides_reach_the_detector_and_typos_fail(tmp_path):
    from er_env import ScanEnv
    from er_env.config import load_env_config

    base = load_env_config("scan_easy")
    over = {**base.detector.overrides, "pipeline.tracker.confirm_m": 2,
            "sage.proposal.min_support": 20}  # fmt: skip
    cfg = dataclasses.replace(base, detector=base.detector.replace(overrides=over))
    env = ScanEnv(cfg, binning=4)
    assert env.detector.cfg.tracker.confirm_m == 2 and env.detector.threshold == 1.2
    assert env.detector.cfg.integration.windows == 1
    assert env.detector.memory.cfg.proposal.min_support == 20
    assert env.detector.memory.cfg.grid.cell_deg == pytest.approx(0.12)  # 0.03 x binning 4
    bad = dataclasses.replace(base, detector=base.detector.replace(overrides={"sage.gird": 1}))
    with pytest.raises(ConfigError, match=r"scan_easy\.detector\.overrides\.sage\.gird"):
        ScanEnv(bad, binning=4)


def test_an_env_file_overrides_one_detector_key(tmp_path):
    from er_env.config import load_env_config

    (tmp_path / "mine.yaml").write_text(
        "inherit: scan\nname: mine\ndetector:\n  overrides:\n    pipeline.threshold: 2.0\n"
    )
    cfg = load_env_config(tmp_path / "mine.yaml")  # inherit finds the packaged scan.yaml
    assert cfg.detector.overrides == {"pipeline.threshold": 2.0,
                                      "pipeline.integration.windows": 1,
                                      "pipeline.crossing_veto_bins": 0.0,
                                      "pipeline.polarity_veto": 1.0,
                                      "sage.persistence.ring": "time"}  # fmt: skip


def test_literal_types_fail_with_the_valid_names():
    data = to_mapping(er_env.config.EnvConfig.default())
    data["action"]["type"] = "discrete"
    with pytest.raises(ConfigError, match=r"scan\.action\.type: 'discrete' is not one of "
                       r"\['discrete_grid', 'continuous', 'sector'\]"):  # fmt: skip
        from_mapping(er_env.config.EnvConfig, data, "scan")


def test_env_type_literals_name_exactly_the_registries():
    import typing

    from er_env.actions import ACTIONS
    from er_env.backends import BACKENDS
    from er_env.observations import OBSERVATIONS
    from er_env.rewards import REWARDS

    hints = {c: typing.get_type_hints(c)["type"] for c in (
        er_env.config.ActionConfig, er_env.config.BackendConfig,
        er_env.config.ObservationConfig, er_env.config.RewardConfig)}  # fmt: skip
    registries = (ACTIONS, BACKENDS, OBSERVATIONS, REWARDS)
    for (cls, hint), registry in zip(hints.items(), registries, strict=True):
        assert set(typing.get_args(hint)) == set(registry), cls.__name__
