"""The repository stands alone: no file points at a design brief outside it or at a folder of
the machine it was written on (a user who clones it has neither)."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: Written in pieces so that this file does not match itself.
FORBIDDEN = re.compile('|'.join([
    r'\.\./' + 'shared',
    r'\b(' + '|'.join(['DES' + 'IGN', 'DYNA' + 'MICS', 'SWIM' + 'MING', 'ENVIRON' + 'MENT'])
    + r')\.md',
    '/' + 'work/', '/' + 'farm/',
]))


def tracked_text_files() -> list[Path]:
    names = subprocess.run(['git', 'ls-files'], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    return [REPO / name for name in names
            if not name.startswith('.ci/') and (REPO / name).suffix not in ('.png', '.gif')]


def test_no_file_points_outside_the_repository():
    files = tracked_text_files()
    assert len(files) > 50  # the listing worked
    hits = []
    for path in files:
        try:
            text = path.read_text()
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        for number, line in enumerate(text.splitlines(), 1):
            if FORBIDDEN.search(line):
                hits.append(f'{path.relative_to(REPO)}:{number}: {line.strip()[:80]}')
    assert not hits, '\n'.join(hits)
