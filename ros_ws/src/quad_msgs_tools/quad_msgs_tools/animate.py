"""
A run drawn as an animation: the links, feet and body seen from the side (and from above).

Two sources, one drawing. A bag with ``robot_markers`` is drawn from those markers (what RViz
draws: the body box, the links as line segments, the feet green in stance and orange in swing,
all in ``odom``), decoded with mcap_ros2 from the bag's own schemas. A bag without markers, or
a run record (``.npz`` of ``simulate --record`` or bringup), is drawn from the link angles and
the body pose through quad_bg_sim.geometry, with the link lengths and hips of the bag's
``sim_info`` (or, for a record that lacks them, of the model built from its name). A record
keeps the planar pose only (x, y, heading): its body is drawn level, the hips where the
deepest foot of the first pose touches the ground, as the simulator's markers do for the
planar models.

Frames fall every ``speed / fps`` seconds of simulated time; each shows the latest state at or
before its time, with the time and the distance walked (body x from its start) overlaid. The
3D models (quad3d, quad3d_held) get a top view under the side view.
"""

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import shutil
from typing import Any, Sequence

import numpy as np

from quad_msgs_tools.errors import BagError

# The models drawn with a top view too.
SPATIAL_MODELS = ('quad3d', 'quad3d_held')
# The output formats: extension -> matplotlib writer.
FORMATS = ('.gif', '.mp4')
# Half the width of the window that follows the robot, m (beyond the robot's own length).
_MARGIN_M = 0.8
_STANCE, _SWING, _LINK, _BODY = '#2ca02c', '#ff7f0e', '#1f3f7f', '#9a9a9a'


class AnimateError(BagError):
    """An input that cannot be drawn, or an output that cannot be written (one line)."""


@dataclass
class Frames:
    """
    The drawn states, one row each.

    :param t: simulated time, s; shape (n,).
    :param segments: link segments in ``odom``, shape (n, k, 2, 3).
    :param feet: foot points, shape (n, m, 3); ``stance``: shape (n, m), bool.
    :param body: the body box's eight corners, shape (n, 8, 3).
    :param centre: the body centre, shape (n, 3).
    :param model: the model's name; ``spatial``: draw a top view too.
    """

    t: np.ndarray
    segments: np.ndarray
    feet: np.ndarray
    stance: np.ndarray
    body: np.ndarray
    centre: np.ndarray
    model: str
    spatial: bool
    title: str


def _box_corners(centre: np.ndarray, rot: np.ndarray, size: Sequence[float]) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return centre + (signs * np.asarray(size) / 2.0) @ rot.T


def _quaternion_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    from quad_bg_sim.geometry import rotation
    return rotation((w, x, y, z))


# -- from a bag's robot_markers ----------------------------------------------------------------
def _marker_frames(reader, topic: str, model: str) -> Frames:
    from quad_msgs_tools.bag_record import _decoders
    decoder = _decoders(reader).get(reader.topics[topic])
    if decoder is None:
        raise AnimateError(f'{reader.path}: cannot decode {topic}')
    rows: dict[int, tuple] = {}
    for message in reader.messages([topic]):
        markers = {m.ns: m for m in decoder(message.data).markers}
        if not {'body', 'links', 'feet'} <= set(markers):
            continue
        body, links, feet = markers['body'], markers['links'], markers['feet']
        stamp = body.header.stamp.sec * 10**9 + body.header.stamp.nanosec
        p, q, s = body.pose.position, body.pose.orientation, body.scale
        centre = np.array([p.x, p.y, p.z])
        corners = _box_corners(centre, _quaternion_matrix(q.w, q.x, q.y, q.z), (s.x, s.y, s.z))
        points = np.array([[v.x, v.y, v.z] for v in links.points]).reshape(-1, 2, 3)
        foot = np.array([[v.x, v.y, v.z] for v in feet.points]).reshape(-1, 3)
        stance = np.array([c.g > 0.6 and c.r < 0.5 for c in feet.colors], dtype=bool)
        if len(stance) != len(foot):
            stance = np.ones(len(foot), dtype=bool)
        rows[stamp] = (points, foot, stance, corners, centre)   # a repeated state: its last
    if not rows:
        raise AnimateError(f'{reader.path}: {topic} holds no robot (body, links, feet markers)')
    stamps = sorted(rows)
    shapes = {(rows[k][0].shape, rows[k][1].shape) for k in stamps}
    if len(shapes) != 1:
        raise AnimateError(f'{reader.path}: the robot markers change shape during the run')
    pick = [rows[k] for k in stamps]
    return Frames(np.array(stamps) / 1e9, np.stack([r[0] for r in pick]),
                  np.stack([r[1] for r in pick]), np.stack([r[2] for r in pick]),
                  np.stack([r[3] for r in pick]), np.stack([r[4] for r in pick]), model,
                  model in SPATIAL_MODELS, f'{model} ({Path(reader.path).name}, robot_markers)')


# -- from link angles and the planar pose (a run record, or a bag without markers) -------------
class Skeleton:
    """
    What quad_bg_sim.geometry needs of a model: joints, legs, link lengths, hips.

    :param joints: joint names in motor order (``<leg>_link<k>``).
    :param link_lengths: per joint, m.
    :param hips: per leg, the hip in the body frame (x, y[, z]), m.
    """

    def __init__(self, joints: Sequence[str], link_lengths: dict[str, float],
                 hips: dict[str, Sequence[float]]) -> None:
        self.joints = tuple(joints)
        self.link_lengths = {k: float(v) for k, v in link_lengths.items()}
        self.hips = {k: tuple(float(x) for x in v) for k, v in hips.items()}
        self.legs = tuple(self.hips)

    def leg_of(self, joint: str) -> str:
        """Return the leg a joint belongs to (the model's naming: ``<leg>_link<k>``)."""
        leg = joint.rsplit('_link', 1)[0]
        if leg not in self.hips and len(self.hips) == 1:
            return next(iter(self.hips))
        return leg


def _skeleton(record) -> Skeleton:
    lengths, hips = record.meta.get('link_lengths'), record.meta.get('hips')
    if isinstance(lengths, dict) and isinstance(hips, dict) and hips:
        return Skeleton(record.joints, lengths, hips)
    from quad_bg_sim.models import build_model   # the engine: only for a record without them
    try:
        model = build_model(record.model)
    except ValueError as exc:
        raise AnimateError(f'cannot build model {record.model!r} for its geometry: {exc}') \
            from None
    return Skeleton(record.joints, dict(model.link_lengths), dict(model.hips))


def record_frames(record, title: str) -> Frames:
    """Frames of a run record (or of a bag read as one), drawn through the geometry."""
    from quad_bg_sim.geometry import hip_height, hips_3d, robot_points
    if len(record.t) == 0:
        raise AnimateError(f'{title}: the run holds no states')
    skeleton = _skeleton(record)
    missing = [j for j in record.joints if j not in skeleton.link_lengths]
    if missing:
        raise AnimateError(f'{title}: no link length for {", ".join(missing)}')
    lift = hip_height(skeleton, record.theta[0])
    hips = hips_3d(skeleton)
    xs, ys = [h[0] for h in hips.values()], [h[1] for h in hips.values()]
    size = (max(max(xs) - min(xs), 0.1), max(max(ys) - min(ys), 0.1), 0.08)
    body_centre = np.mean(np.array(list(hips.values())), axis=0)
    n = len(record.t)
    segs, feet, bodies, centres = [], [], [], []
    for k in range(n):
        x, y, yaw = (float(v) for v in record.body[k, :3])
        pose = np.array([x, y, 0.0, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        rot = _quaternion_matrix(*pose[3:])
        points = robot_points(skeleton, pose, record.theta[k], lift)
        segs.append(np.array([[p[i], p[i + 1]] for p in points.values()
                              for i in range(len(p) - 1)]))
        feet.append(np.array([p[-1] for p in points.values()]))
        centre = pose[:3] + np.array([0.0, 0.0, lift]) + rot @ body_centre
        centres.append(centre)
        bodies.append(_box_corners(centre, rot, size))
    legs = list(points)
    order = [record.legs.index(leg) if leg in record.legs else None for leg in legs]
    stance = np.array([[bool(record.stance[k, i]) if i is not None else True for i in order]
                       for k in range(n)], dtype=bool).reshape(n, len(legs))
    return Frames(np.asarray(record.t, dtype=float), np.stack(segs), np.stack(feet), stance,
                  np.stack(bodies), np.stack(centres), record.model,
                  record.model in SPATIAL_MODELS, title)


# -- the input ---------------------------------------------------------------------------------
def _bag_model(reader) -> str:
    from quad_msgs_tools.bag_record import _decoders
    topic = next((t for t in reader.topics if t.rsplit('/', 1)[-1] == 'sim_info'), None)
    if topic is None:
        return 'robot'
    decoder = _decoders(reader).get(reader.topics[topic])
    for message in reader.messages([topic]):
        try:
            return str(json.loads(decoder(message.data).data).get('model', 'robot'))
        except (ValueError, AttributeError):
            return 'robot'
    return 'robot'


def load_frames(path: str | Path) -> Frames:
    """
    Read what to draw from a bag (directory or .mcap) or a run record (.npz).

    :raises AnimateError: the path is missing or holds nothing to draw (one line).
    :raises BagError: the bag cannot be read.
    """
    path = Path(path)
    if not path.exists():
        raise AnimateError(f'{path}: no such file or directory')
    if path.suffix == '.npz':
        from quad_bg_sim.analysis.run_record import load_record
        try:
            record = load_record(path)
        except ValueError as exc:
            raise AnimateError(str(exc)) from None
        return record_frames(record, f'{record.model} {record.gait or ""} ({path.name})')
    from quad_msgs_tools.reader import BagReader
    reader = BagReader(path)
    markers = next((t for t in sorted(reader.topics) if t.rsplit('/', 1)[-1] == 'robot_markers'
                    and reader.topics[t] == 'visualization_msgs/msg/MarkerArray'), None)
    if markers is not None:
        return _marker_frames(reader, markers, _bag_model(reader))
    has = {t.rsplit('/', 1)[-1] for t in reader.topics}
    if not {'joint_states', 'sim_info'} <= has:
        raise AnimateError(f'{path}: nothing to draw: the bag has neither robot_markers nor '
                           'joint_states with sim_info')
    from quad_msgs_tools.bag_record import record_from_bag
    namespace = next(t for t in reader.topics if t.endswith('/joint_states'))[:-13]
    record = record_from_bag(path, namespace)
    return record_frames(record, f'{record.model} {record.gait or ""} ({path.name})')


# -- drawing -----------------------------------------------------------------------------------
def frame_indices(t: np.ndarray, fps: float, speed: float, start: float | None,
                  end: float | None) -> list[int]:
    """
    Pick the state each frame shows: the latest at or before the frame's time.

    :param t: the states' times, s (sorted).
    :param fps: frames per second of the animation; ``speed``: simulated s per animation s.
    :param start: first simulated time drawn (default: the first state); ``end``: last.
    :return: one state index per frame.
    :raises AnimateError: the window holds no state.
    """
    first = t[0] if start is None else max(start, t[0])
    last = t[-1] if end is None else min(end, t[-1])
    if last < first:
        raise AnimateError(f'--start/--end: the run spans {t[0]:.3f}-{t[-1]:.3f} s, nothing '
                           'to draw in the window asked')
    step = speed / fps
    times = first + step * np.arange(int(math.floor((last - first) / step + 1e-9)) + 1)
    return [max(int(np.searchsorted(t, x, side='right')) - 1, 0) for x in times]


def _hull(points: np.ndarray) -> np.ndarray:
    # Monotone chain: the convex outline of a projected box.
    pts = sorted(set(map(tuple, np.round(points, 9))))
    if len(pts) < 3:
        return np.array(pts)

    def half(seq):
        out: list = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out
    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def writer_for(out: Path, fps: float):
    """
    Return the matplotlib writer of an output file, by its extension.

    :raises AnimateError: an unknown extension, or .mp4 without ffmpeg (one line saying how).
    """
    from matplotlib import animation, rcParams
    suffix = out.suffix.lower()
    if suffix == '.gif':
        return animation.PillowWriter(fps=fps)
    if suffix == '.mp4':
        if shutil.which(rcParams['animation.ffmpeg_path']) is None:
            try:
                import imageio_ffmpeg   # a pip wheel that carries an ffmpeg binary
                rcParams['animation.ffmpeg_path'] = imageio_ffmpeg.get_ffmpeg_exe()
            except ImportError:
                raise AnimateError(f'{out}: writing .mp4 needs ffmpeg: apt-get install ffmpeg '
                                   '(or pip install imageio-ffmpeg), or write a .gif') from None
        return animation.FFMpegWriter(fps=fps, codec='libx264',
                                      extra_args=['-pix_fmt', 'yuv420p'])
    raise AnimateError(f'{out}: unknown output format {out.suffix or "(none)"!r} (use '
                       f'{" or ".join(FORMATS)})')


def check_output(out: Path) -> None:
    """
    Check that the output can be written: a known format, in a writable directory.

    :raises AnimateError: one line naming the path.
    """
    if out.suffix.lower() not in FORMATS:
        raise AnimateError(f'{out}: unknown output format {out.suffix or "(none)"!r} (use '
                           f'{" or ".join(FORMATS)})')
    parent = out.absolute().parent
    if out.is_dir():
        raise AnimateError(f'{out}: is a directory')
    if not parent.is_dir():
        raise AnimateError(f'{out}: the directory {parent} does not exist')
    if not os.access(parent, os.W_OK | os.X_OK) or (out.exists()
                                                    and not os.access(out, os.W_OK)):
        raise AnimateError(f'{out}: not writable')


def render(frames: Frames, out: Path, fps: float = 20.0, speed: float = 1.0,
           start: float | None = None, end: float | None = None,
           width: int = 640) -> dict[str, Any]:
    """
    Write the animation.

    :param width: the image width, pixels (height follows the views).
    :return: ``frames`` (count), ``size`` ((width, height) pixels), ``first_s``/``last_s``
        (simulated times of the first and last frame), ``distance_m``.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Polygon

    check_output(out)
    writer = writer_for(out, fps)
    picks = frame_indices(frames.t, fps, speed, start, end)
    dpi = 100
    rows = 2 if frames.spatial else 1
    height = int(round(width * (0.42 if rows == 1 else 0.8) / 2)) * 2
    width = int(round(width / 2)) * 2
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.90 if rows == 1 else 0.93, bottom=0.1,
                        hspace=0.35)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    # (horizontal, vertical) coordinates of each view: side x-z, top x-y.
    views = [(0, 2), (0, 1)][:rows]
    all_points = np.concatenate([frames.segments.reshape(len(frames.t), -1, 3),
                                 frames.body], axis=1)
    half = _MARGIN_M + max(float(np.ptp(all_points[0, :, 0])) / 2, 0.3)
    z_top = float(np.max(all_points[:, :, 2])) + 0.15
    y_span = float(np.max(np.abs(all_points[:, :, 1] - frames.centre[:1, 1]))) + 0.3
    artists = []
    # No tick labels (laid out anew for every frame, they took most of the time): the ground
    # carries a mark every 0.5 m and a label every metre, the top view a 0.5 m grid.
    lo = float(np.min(all_points[:, :, 0])) - half
    hi = float(np.max(all_points[:, :, 0])) + half
    marks = np.arange(math.floor(lo * 2) / 2, hi + 0.5, 0.5)
    for ax, (h, v) in zip(axes, views):
        ax.set_aspect('equal', adjustable='box')
        ax.set_xticks([])
        ax.set_yticks([])
        if v == 2:
            ax.axhline(0.0, color='#6b4f2a', linewidth=1.5)
            ax.add_collection(LineCollection(
                [[(m, 0.0), (m, -0.05 if m % 1 == 0 else -0.025)] for m in marks],
                colors='#6b4f2a', linewidths=1.0))
            for m in marks[marks % 1 == 0]:
                ax.text(m, -0.06, f'{m:g} m', ha='center', va='top', fontsize=7, clip_on=True)
        else:
            cy = float(frames.centre[0, 1])
            ys = np.arange(math.floor((cy - y_span) * 2) / 2, cy + y_span + 0.5, 0.5)
            ax.add_collection(LineCollection(
                [[(m, ys[0]), (m, ys[-1])] for m in marks]
                + [[(marks[0], y), (marks[-1], y)] for y in ys],
                colors='#dddddd', linewidths=0.6, zorder=0))
        body = Polygon(np.zeros((4, 2)), closed=True, facecolor=_BODY, edgecolor='#555555',
                       alpha=0.8)
        ax.add_patch(body)
        links = LineCollection([], colors=_LINK, linewidths=2.5, capstyle='round')
        ax.add_collection(links)
        feet = ax.scatter(np.zeros(frames.feet.shape[1]), np.zeros(frames.feet.shape[1]),
                          s=30, zorder=3)
        artists.append((ax, h, v, body, links, feet))
    axes[0].set_title(f'side view: {frames.title}', fontsize=9)
    if rows == 2:
        axes[1].set_title('top view', fontsize=9)
    label = axes[0].text(0.01, 0.97, '', transform=axes[0].transAxes, ha='left', va='top',
                         fontsize=8, family='monospace',
                         bbox={'facecolor': 'white', 'alpha': 0.8, 'edgecolor': 'none'})
    x0 = float(frames.centre[0, 0])
    with writer.saving(fig, str(out), dpi):
        for k in picks:
            cx, cy = float(frames.centre[k, 0]), float(frames.centre[k, 1])
            for ax, h, v, body, links, feet in artists:
                body.set_xy(_hull(frames.body[k][:, [h, v]]))
                links.set_segments(frames.segments[k][:, :, [h, v]])
                feet.set_offsets(frames.feet[k][:, [h, v]])
                feet.set_color([_STANCE if s else _SWING for s in frames.stance[k]])
                ax.set_xlim(cx - half, cx + half)
                if v == 2:
                    ax.set_ylim(-0.16, z_top)
                else:
                    ax.set_ylim(cy - y_span, cy + y_span)
            label.set_text(f't = {frames.t[k]:6.2f} s    distance = '
                           f'{frames.centre[k, 0] - x0:+6.2f} m')
            writer.grab_frame()
    plt.close(fig)
    return {'frames': len(picks), 'size': [width, height], 'first_s': float(frames.t[picks[0]]),
            'last_s': float(frames.t[picks[-1]]),
            'distance_m': float(frames.centre[picks[-1], 0] - x0)}
