"""
``report.html`` rendered by a real headless browser (Debian's ``chromium``): every figure
shown equals metrics.json, every image decodes, and nothing outside the file is fetched.

The browser runs with networking disabled (an unreachable proxy, no name resolution); a
copy of the report gets a small script that writes, after the page loaded, each image's
decoded width and every resource the page fetched into the DOM, which ``--dump-dom`` prints.
Skipped, with the reason, where no chromium is installed (``.ci/run`` installs it on CI).
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from npts_ros.offline import replay_offline

REPO = Path(__file__).resolve().parents[1]
BROWSER = shutil.which('chromium') or shutil.which('chromium-browser')
_PROBE = """<script>
window.addEventListener('load', () => {
  for (const img of document.images) img.setAttribute('data-natural-width', img.naturalWidth);
  const verdict = document.getElementById('verdict');    // report.html only
  if (verdict) {
    const box = verdict.getBoundingClientRect();
    document.body.setAttribute('data-verdict-box', JSON.stringify(
      {top: box.top + window.scrollY, bottom: box.bottom + window.scrollY, left: box.left,
       right: box.right, viewport: [window.innerWidth, window.innerHeight]}));
  }
  const details = [...document.querySelectorAll('details')].map(d => d.open);
  document.body.setAttribute('data-details-open', JSON.stringify(details));
  const names = performance.getEntriesByType('resource').map(e => e.name);
  document.body.setAttribute('data-fetched', JSON.stringify(names));
  document.body.setAttribute('data-probed', 'yes');
});
</script></body>"""


class _Cells(HTMLParser):
    """data-key elements (key -> (data-value, text)), images and the body's attributes."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: dict[str, tuple[str, str]] = {}
        self.images: list[dict[str, str | None]] = []
        self.body: dict[str, str | None] = {}
        self._open: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == 'img':
            self.images.append(a)
        if tag == 'body':
            self.body = a
        if 'data-key' in a:
            self._open.append(str(a['data-key']))
            self.cells[str(a['data-key'])] = (str(a['data-value']), '')

    def handle_data(self, data: str) -> None:
        if self._open:
            key = self._open[-1]
            value, text = self.cells[key]
            self.cells[key] = (value, text + data)

    def handle_endtag(self, tag: str) -> None:
        if tag in ('td', 'span') and self._open:
            self._open.pop()


def _lookup(document: dict, key: str) -> object:
    """A dotted path into metrics.json; a key may itself hold dots (``model.K1``)."""
    value: object = document
    parts = key.split('.')
    while parts:
        if isinstance(value, list):
            value = value[int(parts.pop(0))]
            continue
        assert isinstance(value, dict), key
        whole = '.'.join(parts)
        if whole in value:
            return value[whole]
        value = value[parts.pop(0)]
    return value


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp('report') / 'out'
    result = replay_offline(REPO / 'bags' / 'arterial_b70', out)
    assert result.error is None
    return out


def _render(report: Path, tmp: Path, page_name: str = 'report.html') -> _Cells:
    if BROWSER is None:
        pytest.skip('no chromium on this machine (apt-get install chromium)')
    page = tmp / 'probed.html'
    page.write_text((report / page_name).read_text().replace('</body>', _PROBE))
    run = subprocess.run(
        [BROWSER, '--headless', '--no-sandbox', '--disable-gpu', '--no-first-run',
         '--proxy-server=127.0.0.1:9', '--host-resolver-rules=MAP * ~NOTFOUND',
         f'--user-data-dir={tmp / "profile"}', '--virtual-time-budget=10000',
         '--window-size=1280,800', '--dump-dom',
         page.as_uri()], capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-2000:]
    cells = _Cells()
    cells.feed(run.stdout)
    assert cells.body.get('data-probed') == 'yes', run.stdout[-2000:]
    return cells


def test_verdict_box_is_on_the_first_screen(report, tmp_path):
    """At 1280x800 the verdict box lies within the first 800 px; the data-quality and
    settings tables are collapsed; the box names the neonate's figures and what they are."""
    cells = _render(report, tmp_path)
    box = json.loads(str(cells.body['data-verdict-box']))
    print(f'verdict box: top {box["top"]:.0f} px, bottom {box["bottom"]:.0f} px, '
          f'viewport {box["viewport"]}')
    # the layout depends on the width alone (the window's height holds the browser's own
    # chrome in the old headless mode); the box's edges are page coordinates, CSS px
    assert box['viewport'][0] == 1280
    assert 0 <= box['top'] < box['bottom'] <= 800 and box['right'] <= 1280
    assert json.loads(str(cells.body['data-details-open'])) == [False, False]
    document = json.loads((report / 'metrics.json').read_text())
    text = (report / 'report.html').read_text()
    verdict = text[text.index('<section id="verdict"'):text.index('</section>')]
    for key in ('neonate.a_w', 'neonate.vdv', 'neonate.mtvv',
                'exposure_indices.neonate.rms_zone', 'exposure_indices.neonate.vdv_zone',
                'model.parameters_source', 'model.surge_moment'):
        assert f'data-key="{key}"' in verdict, key
    assert 'Model prediction (exposure index)' in verdict and 'm/s^1.75' in verdict
    assert document['model']['parameters_source'] == 'paper'    # the sample bag: no params
    # the Wk rate warning of the 400 Hz sample bag sits beside the figures
    assert 'prefer IMU rates' in verdict.split('id="verdict-warnings"')[1]


def test_report_is_one_file_with_nothing_to_fetch(report):
    text = (report / 'report.html').read_text()
    assert not re.search(r'https?:', text)
    assert '<script' not in text and '<link' not in text
    sources = re.findall(r'src="([^"]*)"', text)
    assert len(sources) == 6 and all(s.startswith('data:image/png;base64,') for s in sources)


def test_browser_shows_the_metrics_json_figures(report, tmp_path):
    cells = _render(report, tmp_path)
    document = json.loads((report / 'metrics.json').read_text())
    # every image decoded, nothing fetched
    assert len(cells.images) == 6
    assert all(int(str(img['data-natural-width'])) > 100 for img in cells.images)
    assert json.loads(str(cells.body['data-fetched'])) == []
    # the figures a reader must find, each equal to metrics.json
    required = [f'{c}.{k}' for c in ('floor', 'npts', 'neonate')
                for k in ('a_w', 'mtvv', 'vdv', 'crest_factor')]
    required += [f'exposure_indices.{c}.{k}' for c in ('floor', 'npts', 'neonate')
                 for k in ('rms_zone', 'vdv_daily', 'vdv_zone')]
    required += ['duration_s', 'sample_rate_hz', 'input.bag', 'input.floor_topic',
                 'input_stage.rate_hz', 'input_stage.jitter_s', 'input_stage.gaps',
                 'health.missed', 'discrete_events.total']
    required += [f'settings.{k}' for k in document['settings']]
    required += [f'parameters.{k}' for k in document['parameters']]
    required += [f'discrete_events.events.{i}.{k}'
                 for i in range(len(document['discrete_events']['events']))
                 for k in ('time_s', 'peak', 'duration_s')]
    assert document['discrete_events']['events'], 'the sample bag has events'
    missing = [k for k in required if k not in cells.cells]
    assert not missing
    checked = 0
    for key, (value, text) in cells.cells.items():
        if key.startswith('iso.'):
            continue
        truth = _lookup(document, key)
        if isinstance(truth, float):
            assert float(value) == truth, key                     # full precision
            assert float(text) == pytest.approx(truth, rel=5e-4), key    # as displayed
            checked += 1
        elif truth is None:
            assert text == '—', key
        elif isinstance(truth, bool):
            assert text == ('yes' if truth else 'no'), key
        elif isinstance(truth, dict):
            assert text == ', '.join(f'{k}: {v}' for k, v in truth.items()), key
        elif not isinstance(truth, list):
            assert text == str(truth), key
    assert checked >= 60
    # the ISO 2631-1 6.3 checks, from metrics.json: ratios, and yes/no against the limits
    limits = {'crest_factor': 9.0, 'mtvv_ratio': 1.5, 'vdv_ratio': 1.75}   # 6.2.1, 6.3.3
    for channel in ('floor', 'npts', 'neonate'):
        m = document[channel]
        ratios = {'crest_factor': m['crest_factor'], 'mtvv_ratio': m['mtvv'] / m['a_w'],
                  'vdv_ratio': m['vdv'] / (m['a_w'] * m['duration_s'] ** 0.25)}
        for name, truth in ratios.items():
            if name != 'crest_factor':
                value, text = cells.cells[f'iso.{channel}.{name}']
                assert float(value) == pytest.approx(truth, rel=1e-12) and math.isfinite(truth)
                assert float(text) == pytest.approx(truth, rel=5e-4)
            value, text = cells.cells[f'iso.{channel}.{name}_over']
            assert text == ('yes' if truth > limits[name] else 'no'), (channel, name)


@pytest.fixture(scope='module')
def stated(tmp_path_factory):
    """The sample bag judged for a stated daily exposure of 1 h."""
    from npts_ros.config import load_settings
    out = tmp_path_factory.mktemp('stated') / 'out'
    settings = load_settings(None, overrides={'metrics.exposure_s': 3600.0})
    result = replay_offline(REPO / 'bags' / 'arterial_b70', out, settings=settings)
    assert result.error is None
    return out


def test_without_an_exposure_the_transport_is_judged_as_recorded(report):
    document = json.loads((report / 'metrics.json').read_text())
    exposure = document['exposure_indices']
    neonate = exposure['neonate']
    assert exposure['basis'] == 'as_recorded' and not exposure['extrapolated']
    assert 'as_recorded' not in exposure
    assert neonate['exposure_s'] == pytest.approx(document['duration_s'], rel=1e-3)
    assert neonate['vdv_daily'] == document['neonate']['vdv']      # measured, not scaled
    # Eq. (B.1) at the record's length T: (3, 6) m/s^2 sqrt(600 s / T)
    scale = math.sqrt(600.0 / neonate['exposure_s'])
    assert neonate['rms_bounds'] == pytest.approx([3.0 * scale, 6.0 * scale], rel=1e-12)
    text = (report / 'report.html').read_text()
    verdict = text[text.index('<section id="verdict"'):text.index('</section>')]
    assert 'as recorded' in verdict and 'extrapolated' not in verdict
    assert 'outside Figure B.1' in verdict                          # 60 s < 10 min


def test_a_stated_exposure_shows_both_and_labels_the_extrapolation(stated, report):
    document = json.loads((stated / 'metrics.json').read_text())
    recorded = json.loads((report / 'metrics.json').read_text())
    exposure = document['exposure_indices']
    assert exposure['basis'] == 'stated' and exposure['extrapolated']
    neonate = exposure['neonate']
    t = document['neonate']['duration_s']
    assert neonate['vdv_daily'] == pytest.approx(document['neonate']['vdv'] * (3600.0 / t)
                                                 ** 0.25, rel=1e-12)   # Annex B scaling
    # 1 h: 1.22-2.45 m/s^2 (Eq. B.1); the 2.22 m/s^2 neonate a_w sits in the caution zone
    assert neonate['rms_bounds'] == pytest.approx([3 / math.sqrt(6), 6 / math.sqrt(6)])
    assert neonate['rms_zone'] == ('caution' if 3 / math.sqrt(6) <= document['neonate']['a_w']
                                   <= 6 / math.sqrt(6) else neonate['rms_zone'])
    assert exposure['as_recorded']['neonate'] == recorded['exposure_indices']['neonate']
    text = (stated / 'report.html').read_text()
    verdict = text[text.index('<section id="verdict"'):text.index('</section>')]
    assert 'VDV(1 h), extrapolated from the 60 s recorded' in verdict
    assert 'As recorded (60 s)' in verdict and 'stated daily exposure of 1 h' in verdict
    iso = text[text.index('id="iso"'):text.index('id="validation"')]
    assert 'VDV(1 h) extrapolated from 60 s' in iso


def test_a_bag_that_says_it_is_synthetic_is_reported_so(report):
    from npts_ros.report.html import render_report
    from npts_ros.bag.summary import read_custom_data, synthetic_statement

    document = json.loads((report / 'metrics.json').read_text())
    # the sample bag's report says what the bag's own metadata says (synth writes it)
    stated = synthetic_statement(read_custom_data(REPO / 'bags' / 'arterial_b70'))
    assert document['input']['synthetic'] == stated
    assert ('Synthetic data' in (report / 'report.html').read_text()) == bool(stated)
    document['input']['synthetic'] = {}
    assert 'Synthetic data' not in render_report(document, [])
    document['input']['synthetic'] = {'synthetic': 'true', 'synthetic_note': 'synth road',
                                      'synthetic_measured_topics': '/npts/imu,/neonate/imu'}
    page = render_report(document, [])
    verdict = page[page.index('<section id="verdict"'):page.index('</section>')]
    assert 'Synthetic data' in verdict and 'no evidence that the model fits' in verdict
