"""The documentation: doc/ builds with Sphinx with warnings as errors, its parameters page lists
every schema key, the README stays a short front door, and no tracked file tells how the
project was built instead of what it is."""
import subprocess
import sys

import pytest

from repo_paths import REPO
from rotpend_ros.core.config import schema_catalogue


# The word the repository must not use, split so that this file does not match itself.
WORD = 'sess' 'ions?'


@pytest.fixture(scope='module')
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp('doc_html')
    done = subprocess.run(
        [sys.executable, '-m', 'sphinx', '-W', '--keep-going', '-q', '-b', 'html',
         str(REPO / 'doc'), str(out)],
        capture_output=True, text=True, cwd=REPO, timeout=600)
    return done, out


@pytest.mark.process
def test_docs_build_with_warnings_as_errors(built):
    done, out = built
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    assert (out / 'index.html').exists() and (out / 'api.html').exists()


@pytest.mark.process
def test_parameters_page_lists_every_schema_key(built):
    done, out = built
    assert done.returncode == 0, done.stderr[-4000:]
    page = (out / 'parameters.html').read_text()
    keys = {spec.name for spec, _ in schema_catalogue()}
    assert len(keys) > 100
    missing = sorted(k for k in keys if f'<code class="docutils literal notranslate"><span '
                     f'class="pre">{k}</span></code>' not in page)
    assert not missing, missing


@pytest.mark.process
def test_api_page_documents_the_core_modules(built):
    done, out = built
    assert done.returncode == 0, done.stderr[-4000:]
    pages = {p.name for p in (out / '_generated' / 'api').glob('*.html')}
    core = REPO / 'rotpend_ros' / 'core'
    for path in core.rglob('*.py'):
        parts = path.relative_to(REPO).with_suffix('').parts
        name = '.'.join(parts[:-1] if path.name == '__init__.py' else parts)
        assert f'{name}.html' in pages, name


@pytest.mark.unit
def test_readme_is_at_most_300_lines():
    assert len((REPO / 'README.md').read_text().splitlines()) <= 300


@pytest.mark.process
def test_no_tracked_file_tells_how_the_project_was_built():
    done = subprocess.run(['git', 'grep', '-n', '-i', '-w', '-E', WORD],
                          capture_output=True, text=True, cwd=REPO)
    assert done.returncode in (0, 1), done.stderr  # 1: nothing found
    assert done.stdout == ''


@pytest.mark.process  # git names the commit
def test_a_results_page_carries_its_provenance_and_the_table(tmp_path):
    from rotpend_ros.results import publish
    page = publish(tmp_path, 'demo_x', 'A title', 'demo --x', {'a': 1}, 'row 1\nrow 2\n')
    text = page.read_text()
    assert text.startswith('# A title\n') and 'row 1\nrow 2\n```' in text
    assert 'demo --x' in text and 'CPUs, load average' in text
    import json
    data = json.loads((tmp_path / 'demo_x.json').read_text())
    assert data['report'] == {'a': 1} and data['command'] == 'demo --x'
    assert data['commit'] and data['machine']['cpus'] >= 1 and data['date'].endswith('UTC')
