"""
The run record: its per-sample arrays, slicing and growing, and its .npz file.

A record written by ``save_record`` and read by ``load_record`` is the same record: every field,
every dtype and every shape; a file that is not such a record is one ValueError naming it.
"""

from dataclasses import fields
import json

import numpy as np
import pytest

from quad_bg_sim.analysis.run_record import load_record, RunRecord, SAMPLE_FIELDS, save_record
from quad_bg_sim.models import build_model

WALKING = ('front', 'rear')


def filled(walking=True, n=7, seed=1):
    """Return a record whose every sample array holds distinct values."""
    rng = np.random.default_rng(seed)
    joints = ('front_link', 'rear_link')
    legs = WALKING if walking else ()
    names = ('drive_front_link', 'drive_rear_link', 'mechanical', 'dissipated_foot_friction',
             'storage')
    return RunRecord(
        model='biped_single' if walking else 'custom', gait='walk' if walking else None,
        joints=joints, legs=legs, walking=walking, power_names=names,
        t=np.arange(n) * 0.002, theta=rng.normal(size=(n, 2)), omega=rng.normal(size=(n, 2)),
        reference=rng.normal(size=(n, 2)), currents=rng.normal(size=(n, 2)),
        body=rng.normal(size=(n, 6)), stance=rng.random((n, len(legs))) > 0.5,
        slip=rng.random((n, len(legs))), energies=rng.normal(size=(n, len(names))),
        stored=rng.normal(size=n), residual=rng.random(n) * 1e-9,
        meta={'body_mass_kg': 600.0, 'gravity': 9.81, 'parameters': {'M_b': 600.0, 'g': 9.81},
              'tables': ['biped_single.yaml'], 'mirrored': False, 'wall_s': 0.5,
              'numpy_float': np.float64(0.25), 'numpy_int': np.int64(3)})


def assert_same_record(a: RunRecord, b: RunRecord) -> None:
    for f in fields(RunRecord):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name in SAMPLE_FIELDS:
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y and type(x) is type(y), f.name


@pytest.mark.parametrize('walking', [True, False])
def test_save_and_load_give_back_every_field_dtype_and_shape(tmp_path, walking):
    record = filled(walking)
    path = save_record(record, tmp_path / 'deep' / 'folder' / 'run.npz')
    assert path == tmp_path / 'deep' / 'folder' / 'run.npz' and path.is_file()
    back = load_record(path)
    # The meta numbers come back as plain JSON numbers.
    assert back.meta.pop('numpy_float') == 0.25 and back.meta.pop('numpy_int') == 3
    record.meta.pop('numpy_float'), record.meta.pop('numpy_int')
    assert_same_record(record, back)
    assert back.stance.dtype == bool and back.t.dtype == np.float64
    assert isinstance(back.joints, tuple) and isinstance(back.power_names, tuple)


def test_an_empty_record_round_trips(tmp_path):
    record = filled(n=0)
    assert_same_record(record, load_record(save_record(record, tmp_path / 'empty.npz')))


def test_a_record_of_a_model_round_trips(tmp_path):
    model = build_model('biped_single')
    names = ('drive_front_link', 'drive_rear_link', 'storage')
    record = RunRecord.empty(model, 'walk', 4, names)
    back = load_record(save_record(record, tmp_path / 'r.npz'))
    assert_same_record(record, back)
    assert back.meta['parameters'] == dict(model.parameters)


# -- what load_record refuses: one ValueError naming the file ---------------------------------
def _with_header(tmp_path, header, arrays=None):
    arrays = {n: getattr(filled(), n) for n in SAMPLE_FIELDS} if arrays is None else arrays
    path = tmp_path / 'edited.npz'
    with open(path, 'wb') as stream:
        np.savez(stream, header=np.array(header), **arrays)
    return path


def _header(**changes):
    record = filled()
    header = {f.name: getattr(record, f.name) for f in fields(record)
              if f.name not in SAMPLE_FIELDS}
    header['meta'] = {}
    header.update(changes)
    return json.dumps({k: v for k, v in header.items() if v is not None})


def _refused(path):
    with pytest.raises(ValueError, match=r'not a run record') as info:
        load_record(path)
    text = str(info.value)
    assert text.startswith(f'{path}: ') and '\n' not in text
    return text


def test_a_missing_file(tmp_path):
    assert 'No such file' in _refused(tmp_path / 'nothing.npz')


def test_a_file_that_is_not_npz(tmp_path):
    path = tmp_path / 'text.npz'
    path.write_text('not a record')
    _refused(path)


def test_an_npz_without_the_header_or_an_array(tmp_path):
    arrays = {n: getattr(filled(), n) for n in SAMPLE_FIELDS}
    path = tmp_path / 'no_header.npz'
    np.savez(path, **arrays)
    assert 'header' in _refused(path)
    del arrays['theta']
    assert 'theta' in _refused(_with_header(tmp_path, _header(), arrays))


def test_a_header_that_is_not_json(tmp_path):
    _refused(_with_header(tmp_path, '{model: biped'))


def test_an_object_array_is_not_unpickled(tmp_path):
    arrays = {n: getattr(filled(), n) for n in SAMPLE_FIELDS}
    path = tmp_path / 'pickled.npz'
    np.savez(path, header=np.array([{'model': 'x'}], dtype=object), **arrays)
    _refused(path)


@pytest.mark.parametrize('cut', ['empty', 'half', 'end'])
def test_a_truncated_file(tmp_path, cut):
    data = save_record(filled(), tmp_path / 'whole.npz').read_bytes()
    path = tmp_path / 'cut.npz'
    path.write_bytes({'empty': b'', 'half': data[:len(data) // 2], 'end': data[:-10]}[cut])
    _refused(path)


@pytest.mark.parametrize('header, named', [
    (_header(joints=None), 'lacks joints'), (_header(model=None), 'lacks model'),
    (_header(colour='red'), 'unknown header keys colour'), ('[1, 2]', 'JSON list'),
    (_header(joints='front_link'), 'wrong type: joints'), (_header(walking=1), 'walking'),
    (_header(gait=3), 'gait'), (_header(meta=[]), 'meta')])
def test_a_header_with_wrong_keys_or_values(tmp_path, header, named):
    assert named in _refused(_with_header(tmp_path, header))


@pytest.mark.parametrize('name, shape', [('theta', (7, 3)), ('t', (7, 1)), ('stance', (6, 2)),
                                         ('energies', (7,))])
def test_an_array_of_the_wrong_shape(tmp_path, name, shape):
    arrays = {n: getattr(filled(), n) for n in SAMPLE_FIELDS}
    arrays[name] = np.zeros(shape)
    assert name in _refused(_with_header(tmp_path, _header(), arrays))


# -- the record's own operations -------------------------------------------------------------
def test_part_resized_and_copy_into():
    record = filled(n=7)
    piece = record.part(2, 5)
    assert len(piece.t) == 3 and piece.meta is record.meta
    for name in SAMPLE_FIELDS:
        np.testing.assert_array_equal(getattr(piece, name), getattr(record, name)[2:5])
    piece.theta[:] = 0.0
    assert record.theta[2:5].any()                    # a part is a copy
    grown = record.resized(10)
    assert grown.meta == record.meta and grown.meta is not record.meta
    for name in SAMPLE_FIELDS:
        a, b = getattr(record, name), getattr(grown, name)
        assert b.shape == (10,) + a.shape[1:] and b.dtype == a.dtype, name
        np.testing.assert_array_equal(b[:7], a)
        assert not b[7:].any(), name
    shrunk = record.resized(3)
    np.testing.assert_array_equal(shrunk.energies, record.energies[:3])
    target = filled(n=7, seed=2)
    target.copy_into(4, record, 2)
    for name in SAMPLE_FIELDS:
        np.testing.assert_array_equal(getattr(target, name)[4:6], getattr(record, name)[:2])
    np.testing.assert_array_equal(record.energy('mechanical'), record.energies[:, 2])


@pytest.mark.parametrize('model_id', ['leg', 'biped_single', 'quad'])
def test_an_empty_record_has_the_model_shapes_and_its_stated_size(model_id):
    model = build_model(model_id)
    names = tuple(f'drive_{j}' for j in model.joints) + ('mechanical', 'storage')
    n = 5
    record = RunRecord.empty(model, 'g', n, names)
    nj, nl = len(model.joints), len(model.legs) if model.walking else 0
    shapes = {'t': (n,), 'theta': (n, nj), 'omega': (n, nj), 'reference': (n, nj),
              'currents': (n, nj), 'body': (n, 6), 'stance': (n, nl), 'slip': (n, nl),
              'energies': (n, len(names)), 'stored': (n,), 'residual': (n,)}
    assert {name: getattr(record, name).shape for name in SAMPLE_FIELDS} == shapes
    assert record.legs == (tuple(model.legs) if model.walking else ())
    assert record.gait == 'g' and record.power_names == names
    used = sum(getattr(record, name).nbytes for name in SAMPLE_FIELDS)
    assert RunRecord.bytes_per_sample(model, names) * n == used
