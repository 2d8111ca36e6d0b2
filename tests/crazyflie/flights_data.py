"""Where the shared real flights are: ``../shared/data/flights`` beside the clone (CI has it).

In a git worktree (``.git`` is a file naming the main checkout's git directory) the main
checkout's sibling ``shared/`` is used when the worktree has none beside it.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BAG_FLIGHT = "tamash-wo-glove-2018-11-20-17-23-14"
FLIGHT_NAMES = ("evgeny-with-glove-2018-11-20-18-05-51", "evgeny-wo-glove-2018-11-20-18-07-41", BAG_FLIGHT)


def _candidates() -> list[Path]:
    out = [ROOT.parent / "shared" / "data" / "flights"]
    git = ROOT / ".git"
    if git.is_file() and git.read_text().startswith("gitdir:"):
        main_git = Path(git.read_text().split(":", 1)[1].strip())  # <main>/.git/worktrees/<name>
        out.append(main_git.parents[2].parent / "shared" / "data" / "flights")
    return out


def flights_dir() -> Path:
    """The flights folder; fails the test loudly when the shared data are missing."""
    for path in _candidates():
        if path.is_dir() and any(path.iterdir()):
            return path
    raise AssertionError(f"the real flights are missing: expected {_candidates()[0]} "
                         "(shared/data/flights beside the clone)")
