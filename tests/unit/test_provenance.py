"""ufvm.provenance: the commit and working-tree state recorded with every result."""

import shutil
import subprocess

import pytest

from ufvm import provenance


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_commit_matches_git_in_a_checkout():
    try:
        ref = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=provenance.ROOT, capture_output=True,
                             text=True, check=True).stdout.strip()
    except subprocess.CalledProcessError:
        pytest.skip("not a git checkout")
    assert provenance.git_commit() == ref
    full = provenance.git_commit(short=False)
    assert len(full) == 40 and full.startswith(ref)
    assert provenance.git_dirty(["ufvm"]) in (True, False)


def test_outside_a_checkout(tmp_path):
    assert provenance.git_commit(root=tmp_path) == "unknown"
    assert provenance.git_dirty(root=tmp_path) is None


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_untracked_files_count_only_when_asked(tmp_path):
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    (tmp_path / "new.txt").write_text("x")
    assert provenance.git_dirty(root=tmp_path) is True
    assert provenance.git_dirty(root=tmp_path, untracked=False) is False
