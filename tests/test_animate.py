"""
``animate``: a bag (bringup's, its robot_markers) and run records rendered to GIFs.

Each GIF has the frames the fps and the run's length ask for, the size asked for, and frames
that differ (the robot moves). The bag's markers and the geometry drawn from the link angles
(run record, or the bag without its markers) put the feet and the body at the same points.
Bad input gives one line and exit 2.
"""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import nodes_support as ns  # noqa: E402,I100

sys.path.insert(0, str(ns.SRC / 'quad_msgs_tools' / 'test'))
from bagfactory import string_bag  # noqa: E402,I100

BAG_DOMAIN = 93
DURATION_S = 1.5


def animate(*args, timeout=120):
    return subprocess.run(ns.executable('quad_msgs_tools', 'animate') + [str(a) for a in args],
                          capture_output=True, text=True, timeout=timeout,
                          env=ns.ros_env(BAG_DOMAIN))


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """Record a short lockstep bringup run of the quad trot; return its bag and run record."""
    work = tmp_path_factory.mktemp('animate')
    result = subprocess.run(ns.executable('quad_bg_sim', 'bringup') + [
        '--model', 'quad', '--gait', 'trot', '--duration', str(DURATION_S), '--rtf', '0',
        '--record', str(work / 'bag'), '--out', str(work / 'out')], env=ns.ros_env(BAG_DOMAIN),
        capture_output=True, text=True, timeout=300, cwd=work)
    assert result.returncode == 0, result.stderr[-3000:]
    return {'bag': work / 'bag', 'record': work / 'out' / 'record.npz', 'work': work}


def gif_frames(path):
    from PIL import Image
    with Image.open(path) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert('RGB'), dtype=np.int16))
        return im.size, frames


def check_gif(path, summary, width, count):
    size, frames = gif_frames(path)
    assert summary['frames'] == len(frames) == count
    assert size == tuple(summary['size']) and size[0] == width
    # The robot moves: the frames differ, and more than the overlaid text would make them.
    changed = [np.mean(np.any(a != b, axis=2)) for a, b in zip(frames, frames[1:])]
    assert min(changed) > 0 and np.mean(changed) > 0.002, changed


@pytest.mark.dds
@pytest.mark.slow
def test_a_bag_renders_from_its_robot_markers(run, tmp_path):
    out = tmp_path / 'bag.gif'
    result = animate(run['bag'], '--out', out, '--fps', '10', '--width', '320')
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    # Frames every 0.1 s of the markers' span (30 Hz of wall time: the span ends near 1.5 s).
    check_gif(out, summary, 320, summary['frames'])
    assert DURATION_S * 10 - 1 <= summary['frames'] <= DURATION_S * 10 + 1
    assert summary['distance_m'] > 0.2, summary      # the trot walks forward


@pytest.mark.dds
@pytest.mark.slow
def test_a_run_record_renders_with_speed_and_window(run, tmp_path):
    out = tmp_path / 'record.gif'
    result = animate(run['record'], '--out', out, '--fps', '8', '--speed', '0.5',
                     '--start', '0.5', '--end', '1.25', '--width', '300')
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    # 0.75 s at half speed, 8 frames per second: 12 steps of 1/16 s, 13 frames.
    check_gif(out, summary, 300, 13)
    assert summary['first_s'] == pytest.approx(0.5) and summary['last_s'] == pytest.approx(1.25)


@pytest.mark.dds
@pytest.mark.slow
def test_markers_and_geometry_draw_the_same_robot(run):
    from quad_bg_sim.analysis.run_record import load_record
    from quad_msgs_tools.animate import load_frames, record_frames
    from quad_msgs_tools.bag_record import record_from_bag
    markers = load_frames(run['bag'])
    for record in (load_record(run['record']), record_from_bag(run['bag'])):
        drawn = record_frames(record, 'x')
        for k in range(0, len(markers.t), 7):
            j = int(np.argmin(np.abs(drawn.t - markers.t[k])))
            assert drawn.t[j] == pytest.approx(markers.t[k], abs=1e-9)
            np.testing.assert_allclose(drawn.feet[j], markers.feet[k], atol=1e-6)
            np.testing.assert_allclose(drawn.body[j], markers.body[k], atol=1e-6)
            assert (drawn.stance[j] == markers.stance[k]).all()


@pytest.mark.slow
def test_a_3d_run_record_gets_a_top_view(tmp_path):
    record = tmp_path / 'quad3d.npz'
    sim = subprocess.run(ns.executable('quad_bg_sim', 'simulate') + [
        '--model', 'quad3d', '--duration', '0.5', '--quiet', '--json', '--record', str(record)],
        capture_output=True, text=True, timeout=300, env=ns.ros_env(BAG_DOMAIN))
    assert sim.returncode == 0, sim.stderr
    out = tmp_path / 'q3.gif'
    result = animate(record, '--out', out, '--fps', '10', '--width', '320')
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    check_gif(out, summary, 320, 6)
    # Side view over a top view: taller than the side view alone (0.42 of the width).
    assert summary['size'][1] > 0.7 * 320


@pytest.mark.parametrize('case, message', [
    ('missing', 'no such file or directory'),
    ('not_a_bag', 'not an MCAP file'),
    ('no_topics', 'nothing to draw: the bag has neither robot_markers nor joint_states'),
    ('not_a_record', 'not a run record'),
    ('extension', "unknown output format '.avi'"),
    ('unwritable', 'does not exist'),
    ('fps', '--fps must be a positive number'),
    ('window', 'nothing to draw in the window asked'),
])
def test_bad_input_is_one_line(tmp_path, case, message):
    good = tmp_path / 'good'
    string_bag(good, times=(1,), text='x')      # a readable bag without the robot
    out = tmp_path / 'out.gif'
    args = {
        'missing': [tmp_path / 'nope', '--out', out],
        'not_a_bag': [tmp_path / 'junk.mcap', '--out', out],
        'no_topics': [good, '--out', out],
        'not_a_record': [tmp_path / 'junk.npz', '--out', out],
        'extension': [good, '--out', tmp_path / 'out.avi'],
        'unwritable': [good, '--out', tmp_path / 'no' / 'such' / 'dir' / 'x.gif'],
        'fps': [good, '--out', out, '--fps', '0'],
        'window': [tmp_path / 'tiny.npz', '--out', out, '--start', '100'],
    }[case]
    (tmp_path / 'junk.mcap').write_bytes(b'not mcap at all' * 10)
    (tmp_path / 'junk.npz').write_bytes(b'PK not a zip')
    if case == 'window':
        _tiny_record(tmp_path / 'tiny.npz')
    result = animate(*args)
    assert result.returncode == 2, result.stderr + result.stdout
    assert result.stderr.count('\n') == 1 and message in result.stderr, result.stderr
    assert result.stderr.startswith('animate: error: ') and 'Traceback' not in result.stderr
    assert not out.exists()


def _tiny_record(path):
    from quad_bg_sim.analysis.run_record import RunRecord, save_record
    joints = ('leg_link1', 'leg_link2')
    n = 3
    record = RunRecord(
        model='leg', gait=None, joints=joints, legs=('leg',), walking=False, power_names=(),
        t=np.arange(n) * 0.1, theta=np.zeros((n, 2)), omega=np.zeros((n, 2)),
        reference=np.zeros((n, 2)), currents=np.zeros((n, 2)), body=np.zeros((n, 6)),
        stance=np.ones((n, 1), dtype=bool), slip=np.zeros((n, 1)), energies=np.zeros((n, 0)),
        stored=np.zeros(n), residual=np.zeros(n),
        meta={'link_lengths': {'leg_link1': 0.3, 'leg_link2': 0.3}, 'hips': {'leg': [0, 0]}})
    save_record(record, path)


def test_mp4_without_ffmpeg_says_how_to_get_it(tmp_path):
    import importlib.util
    import shutil
    if shutil.which('ffmpeg') or importlib.util.find_spec('imageio_ffmpeg'):
        pytest.skip('ffmpeg is available here')
    good = string_bag(tmp_path / 'good', times=(1,), text='x')
    result = animate(good, '--out', tmp_path / 'x.mp4')
    assert result.returncode == 2 and result.stderr.count('\n') == 1, result.stderr
    assert 'writing .mp4 needs ffmpeg: apt-get install ffmpeg' in result.stderr


@pytest.mark.dds
@pytest.mark.slow
def test_a_run_renders_to_mp4_where_ffmpeg_is(run, tmp_path):
    import shutil
    if not shutil.which('ffmpeg'):
        pytest.skip('no ffmpeg here (the GIF tests cover the drawing)')
    out = tmp_path / 'run.mp4'
    result = animate(run['record'], '--out', out, '--fps', '10', '--width', '320')
    assert result.returncode == 0, result.stderr
    assert out.stat().st_size > 1000 and json.loads(result.stdout)['frames'] == 16
