"""
The benchmark report (bench/report.py) renders the committed results; nothing is measured here.

docs/benchmarks.md is prose with generated blocks between markers: rendering the committed
bench/results/*.json into it changes nothing (the committed file is up to date and the prose is
kept), every results file's key figures appear, and a missing or failed suite says so.
"""

import json
from pathlib import Path
import re
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from bench import report  # noqa: E402
from bench.report import _f  # noqa: E402

RESULTS = ROOT / 'bench' / 'results'


def _results(name: str) -> dict:
    return json.loads((RESULTS / f'{name}.json').read_text())


def _names(text: str) -> list[str]:
    """Return the names of the blocks in ``text``, in order."""
    return re.findall(r'^<!-- bench:([\w.]+) -->$', text, re.M)


def _prose(text: str) -> str:
    """Return the text with every generated block emptied."""
    return report.BLOCK.sub(lambda m: m['name'], text)


def test_the_committed_report_is_the_rendering_of_the_committed_results(tmp_path):
    out = tmp_path / 'benchmarks.md'
    out.write_text(report.DOC.read_text())
    report.write_report(path=out)
    assert out.read_text() == report.DOC.read_text()


def test_every_results_file_has_its_key_figures_in_the_report(tmp_path):
    out = Path(report.write_report(path=tmp_path / 'benchmarks.md')).read_text()
    assert _prose(out) == _prose(report.DOC.read_text())
    assert sorted(_names(out)) == sorted(_names(report.TEMPLATE.read_text()))
    expected = {
        'offline': [_f(c['rtf_loop']) for c in _results('offline')['cases'] if c['rtf_loop']],
        'accuracy': [_f(r['theta_max_rad']) for c in _results('accuracy')['cases']
                     for r in c['rows']],
        'bgt': [f'**{_f(e["ratio_warm"])}×**'
                for e in _results('bgt')['couplings'].values()],
        'realtime': [_f(r['achieved_rtf'], 4) for r in _results('realtime')['runs']],
        'sim_profile': [f'{_results("sim_profile")["tick_samples"]} tick samples'],
        'growth': [f'| chain {m["links"]} | {m["n_states"]} | {m["n_bonds"]} |'
                   for m in _results('growth')['chain']],
        'soak': [f'| {name} | {_f(r["start_mb"])} | {_f(r["end_mb"])} | {_f(r["growth_mb"])} |'
                 for name, r in _results('soak')['rss_mb'].items()],
        'sweep': [f'| {c["backend"]} | {c["workers"]} | {c["runs"]} | {c["chunk_size"]} | '
                  f'{_f(c["runs_per_min"])} |' for c in _results('sweep')['cases']],
    }
    blocks = {m['name']: m['body'] for m in report.BLOCK.finditer(out)}
    for suite, figures in expected.items():
        assert figures, suite
        for figure in figures:
            assert figure in blocks[suite], (suite, figure)


def test_a_missing_or_failed_suite_says_so_and_the_others_still_render(monkeypatch):
    real = report.load_results

    def load(suite: str, quick: bool = False):
        return {'bgt': {'error': 'Traceback: boom'}, 'soak': None}.get(suite, real(suite))
    monkeypatch.setattr(report, 'load_results', load)
    blocks = report.render_blocks()
    assert 'Suite failed' in blocks['bgt'] and 'boom' in blocks['bgt']
    assert 'Not run yet: `python -m bench soak`' in blocks['soak']
    assert 'BondGraphTools (leg, thesis couplings) | not measured |' in blocks['targets']
    assert _f(_results('growth')['chain'][-1]['derive_s']) in blocks['growth']


def test_a_block_the_document_lacks_is_appended_to_it():
    text = report.render('# Benchmarks\n')
    assert text.startswith('# Benchmarks\n')
    assert sorted(_names(text)) == sorted(_names(report.TEMPLATE.read_text()))
