# SPDX-License-Identifier: Apache-2.0
"""Profiles: the presets load with the issue's figures, bad files fail with one clear line."""
import pytest
from rov_tether.profile import from_mapping, load, PRESETS, ProfileError

pytestmark = pytest.mark.unit


def test_presets_hold_the_issue_figures():
    for name in PRESETS:
        assert load(name).name == name
    lossy = load('lossy')
    for d in (lossy.forward, lossy.reverse):
        assert d.delay == pytest.approx(0.2) and d.jitter == pytest.approx(0.05)
        assert d.loss == pytest.approx(0.05) and d.bandwidth == 0
    outage = load('outage')
    assert outage.forward == lossy.forward
    assert [(o.start, o.duration) for o in outage.outages] == [(30.0, 10.0)]
    thin = load('thin')
    assert thin.forward.bandwidth == 1200 and thin.reverse.bandwidth == 1200
    assert thin.forward.loss == pytest.approx(0.05)
    assert load('clean').forward.is_clean
    radio = load('radio')
    assert radio.forward.burst is not None
    assert 0.01 < radio.forward.burst.mean_loss < 0.03


def test_per_direction_override_and_extends(tmp_path):
    path = tmp_path / 'mine.yaml'
    path.write_text('extends: lossy\nloss: 0.1\nreverse: {delay_ms: 50}\n'
                    'outages: [{start_s: 1, duration_s: 2}]\n')
    p = load(str(path))
    assert p.forward.loss == pytest.approx(0.1) and p.forward.delay == pytest.approx(0.2)
    assert p.reverse.delay == pytest.approx(0.05) and p.reverse.loss == pytest.approx(0.1)
    assert p.outages[0].end == pytest.approx(3.0)


@pytest.mark.parametrize('data, words', [
    ({'loss': 1.5}, 'loss=1.5'),
    ({'delay_ms': 'slow'}, 'delay_ms'),
    ({'latency': 3}, "unknown key 'latency'"),
    ({'burst': {'p_enter': 0.1}}, 'p_leave'),
    ({'outages': [{'start_s': 1}]}, 'outages[0]'),
    ({'outages': [{'start_s': 1, 'duration_s': 5}, {'start_s': 2, 'duration_s': 1}]},
     'overlap'),
    ({'reorder': 0.1}, 'reorder_delay_ms'),
    ({'jitter': 'pareto'}, 'uniform or normal'),
    ({'forward': {'speed': 1}}, "unknown key 'speed'"),
])
def test_bad_profiles_name_the_key(data, words):
    with pytest.raises(ProfileError, match='.*' + words.replace('[', r'\[').replace(']', r'\]')):
        from_mapping(data, 'x.yaml')


def test_unknown_preset_lists_the_presets():
    with pytest.raises(ProfileError, match='presets: clean'):
        load('nonesuch')
