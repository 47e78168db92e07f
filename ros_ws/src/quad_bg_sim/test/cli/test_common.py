"""What the command-line entry points share: output paths checked before any work."""

import pytest

from quad_bg_sim.cli.common import check_writable


def test_a_writable_path_is_accepted_and_left_as_it_was(tmp_path):
    target = tmp_path / 'new' / 'deeper' / 'out.json'
    assert check_writable(target, '--out') == target
    assert not target.exists() and target.parent.is_dir()
    existing = tmp_path / 'old.json'
    existing.write_text('kept')
    check_writable(existing, '--out')
    assert existing.read_text() == 'kept'


def test_a_path_under_a_file_is_refused(tmp_path):
    (tmp_path / 'afile').write_text('')
    with pytest.raises(ValueError, match=r'^--plot: cannot write .*afile/x.png \(.*afile is a '
                                         r'file, not a folder\)'):
        check_writable(tmp_path / 'afile' / 'x.png', '--plot')


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r'^parameter metrics_file: .* is a directory'):
        check_writable(tmp_path, 'parameter metrics_file')
