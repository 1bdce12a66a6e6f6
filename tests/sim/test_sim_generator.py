"""DroneGenerator: the exact draws per drone, configs it is built from, and the drones a world
adds at reset (random targets, extra targets with their own stream)."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import EMPTY_SCENE, replace

from er_core.sim import DroneGenerator, SyntheticWorld, load_scenario
from er_core.sim.config import RandomTargetsConfig, TargetConfig
from er_core.sim.movers import Drone

RANGES = dict(az_deg=(-5.0, 5.0), range_m=(900.0, 1100.0), alt_m=(40.0, 60.0))


def test_draw_order_with_manoeuvres_is_state_model_bearing_range_alt_speed_sense_spin():
    gen = DroneGenerator(2, ("m30t", "mavic3"), **RANGES, speed_m_s=(5.0, 9.0),
                         states=("hover", "translate"), manoeuvres=True)  # fmt: skip
    got = gen(np.random.default_rng(4))
    r = np.random.default_rng(4)
    for tc in got:
        state = str(r.choice(gen.states))
        assert tc == TargetConfig(
            model=str(r.choice(gen.models)),
            state=state,
            az_deg=float(r.uniform(-5.0, 5.0)),
            range_m=float(r.uniform(900.0, 1100.0)),
            alt_m=float(r.uniform(40.0, 60.0)),
            speed_m_s=float(r.uniform(5.0, 9.0)) if state != "hover" else 0.0,
            direction=float(r.choice([-1.0, 1.0])),
            spin_deg_s=float(r.uniform(45.0, 180.0)),
        )
    assert len(got) == 2


def test_one_state_and_no_manoeuvres_draw_only_model_bearing_range_alt_speed():
    gen = DroneGenerator(3, ("mavic3",), **RANGES, speed_m_s=(15.0, 25.0))
    got = gen(np.random.default_rng(9))
    r = np.random.default_rng(9)
    for tc in got:
        model = str(r.choice(gen.models))
        az, rng_m, alt, v = (float(r.uniform(*b)) for b in (*RANGES.values(), (15.0, 25.0)))
        assert tc == TargetConfig(model, "approach", az, rng_m, alt, v)
    # nothing else was drawn: both streams are at the same place
    a, b = np.random.default_rng(9), r
    gen(a)
    assert a.uniform() == b.uniform()


def test_from_config_takes_the_fields_of_random_targets_and_overrides():
    rt = RandomTargetsConfig.default().replace(count=4)
    gen = DroneGenerator.from_config(rt, manoeuvres=True)
    assert (gen.count, gen.models, gen.states, gen.az_deg) == (4, rt.models, rt.states, rt.az_deg)
    assert gen.manoeuvres and len(gen(np.random.default_rng(0))) == 4
    with pytest.raises(ValueError, match="count=-1 must be >= 0"):
        DroneGenerator(-1, ("m30t",), **RANGES, speed_m_s=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"models=\(\) and states=\('approach',\) must be"):
        DroneGenerator(1, (), **RANGES, speed_m_s=(1.0, 2.0))


def test_world_draws_its_random_targets_with_an_injected_generator():
    cfg = replace(load_scenario("many_targets"), scene=EMPTY_SCENE, distractors=())
    default = SyntheticWorld(cfg, seed=3)
    same = SyntheticWorld(
        cfg, seed=3, generator=DroneGenerator.from_config(cfg.random_targets, manoeuvres=True)
    )
    n_fixed = len(cfg.targets)
    assert len(default.targets) == n_fixed + cfg.random_targets.count
    assert [d.cfg for d in default.targets] == [d.cfg for d in same.targets]
    assert [d.track_id for d in default.targets] == list(range(len(default.targets)))
    none = SyntheticWorld(cfg, seed=3, generator=replace(same.generator, count=0))
    assert len(none.targets) == n_fixed


def test_extra_targets_follow_the_scenario_objects_with_streams_of_their_own():
    cfg = load_scenario("kite_distractor")
    w = SyntheticWorld(cfg, seed=0)
    n = len(w.objects)
    extra = DroneGenerator(2, ("m30t",), **RANGES, speed_m_s=(15.0, 25.0))
    drawn = extra(np.random.default_rng(1))
    w.reset(seed=0, extra_targets=drawn, extra_rng=np.random.default_rng(2))
    added = w.objects[n:]
    assert [o.track_id for o in added] == [n, n + 1]
    assert all(isinstance(o, Drone) for o in added) and [o.cfg for o in added] == list(drawn)
    first = [o.wob_ph.copy() for o in added]
    w.reset(seed=0, extra_targets=drawn, extra_rng=np.random.default_rng(2))
    assert all(np.array_equal(a, o.wob_ph) for a, o in zip(first, w.objects[n:], strict=True))
    # the scenario's own objects do not depend on the extras
    plain = SyntheticWorld(cfg, seed=0)
    for a, o in zip(plain.targets, w.targets[: len(plain.targets)], strict=True):
        assert a.track_id == o.track_id and np.array_equal(a.wob_ph, o.wob_ph)
