"""config/bag_tools.yaml: the shipped defaults load; malformed files name the field."""

import pytest

from quad_gait.config import config_path
from quad_msgs_tools.config import CONFIG_FILE, load_config, PACKAGE


def test_shipped_defaults():
    record, play = load_config()
    assert config_path(CONFIG_FILE, PACKAGE).name == 'bag_tools.yaml'
    assert 0 < record.chunk_interval_s <= 1.0       # the crash-loss bound the docs promise
    assert record.compression in ('none', 'zstd', 'lz4')
    assert play.rate == 1.0 and play.clock_rate_hz >= 0


@pytest.mark.parametrize('text, message', [
    ('record: {}\nplay: {}\n', 'record.chunk_interval_s is missing'),
    ('[1, 2]\n', 'expected a mapping'),
    ('play: {}\n', 'no record mapping'),
    (': :\n', 'not valid YAML'),
])
def test_malformed(tmp_path, text, message):
    path = tmp_path / 'c.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_config(path)


def test_wrong_type(tmp_path):
    good = config_path(CONFIG_FILE, PACKAGE).read_text()
    path = tmp_path / 'c.yaml'
    path.write_text(good.replace('queue_depth: 1000', 'queue_depth: lots', 1))
    with pytest.raises(ValueError, match="record.queue_depth must be a int, got 'lots'"):
        load_config(path)
    with pytest.raises(ValueError, match='cannot read'):
        load_config(tmp_path / 'none.yaml')
