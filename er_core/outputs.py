"""The output rule every command follows, and what a Ctrl-C leaves behind.

Rule: a command's output folder (or file) must be absent or empty; a non-empty one is
refused unless ``--overwrite``, which clears it first, so a folder never mixes two runs.
A run stopped by Ctrl-C keeps its partial output under ``<out>.interrupted``, never under
the final name, and says so in one line (:class:`Interrupted`).

A shipped file inside the package (the verifier's weights) is named as such when refused
(:func:`is_shipped`).
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

OVERWRITE_HELP = "clear a non-empty output folder first (without it, one is refused)"
"""The ``--overwrite`` help every command shows."""

INTERRUPTED_SUFFIX = ".interrupted"


class Interrupted(Exception):
    """A Ctrl-C, with the one line that says what was kept (``what``: the job's own words
    on the partial output, e.g. how many episodes had finished)."""

    def __init__(self, kept: Path | None, what: str = ""):
        self.kept = kept
        where = f"partial output kept in {kept}" if kept is not None else "nothing was written"
        if kept is not None and what:
            where += f" ({what})"
        super().__init__(f"interrupted (Ctrl-C); {where}")


class PartialOutput(KeyboardInterrupt):
    """A Ctrl-C that a job caught to save what it had finished; ``what`` says what that is
    (:func:`output_folder` puts it into the :class:`Interrupted` line)."""

    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


def is_shipped(path: str | Path) -> bool:
    """Whether ``path`` is a file shipped inside the ``er_core`` package (its weights)."""
    import er_core

    package = Path(er_core.__file__).resolve().parent
    target = Path(path).resolve()
    return target.is_relative_to(package / "chg" / "weights")


def _guard_clear(path: Path) -> None:
    here = Path.cwd().resolve()
    target = path.resolve()
    if here == target or here.is_relative_to(target) or (target / ".git").exists():
        raise ValueError(f"--overwrite would clear {path}, which holds this folder or a checkout")


def prepare_output(path: str | Path, *, overwrite: bool) -> Path:
    """Apply the rule to the output folder ``path``: afterwards it is absent (the job creates
    it). Raises ``FileExistsError`` naming ``--overwrite`` for a non-empty folder."""
    path = Path(path)
    if path.is_file():
        return prepare_output_file(path, overwrite=overwrite)
    if path.is_dir():
        n = sum(1 for _ in path.iterdir())
        if n and not overwrite:
            raise FileExistsError(f"{path} is not empty ({n} entries); --overwrite clears it first")
        if n:
            _guard_clear(path)
            shutil.rmtree(path)
        else:
            path.rmdir()
    return path


def prepare_output_file(path: str | Path, *, overwrite: bool) -> Path:
    """The rule for a single output file: an existing one is refused unless ``overwrite``
    (a shipped one, :func:`is_shipped`, with a message that says so)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder; expected a file name")
    if path.exists() and not overwrite:
        if is_shipped(path):
            raise FileExistsError(
                f"{path} is a file shipped with EventRadar; write elsewhere, or add "
                "--overwrite to replace the shipped file on purpose"
            )
        raise FileExistsError(f"{path} exists; --overwrite replaces it")
    return path


def set_aside(path: str | Path) -> Path | None:
    """Move a partial output to ``<path>.interrupted`` (replacing an older one); returns the
    new place, or None when nothing had been written."""
    path = Path(path)
    if not path.exists():
        return None
    aside = path.with_name(path.name + INTERRUPTED_SUFFIX)
    if aside.is_dir():
        shutil.rmtree(aside)
    elif aside.exists():
        aside.unlink()
    path.rename(aside)
    return aside


@contextmanager
def output_folder(path: str | Path, *, overwrite: bool) -> Iterator[Path]:
    """:func:`prepare_output`, then run the body; a Ctrl-C in it sets the partial output
    aside (:func:`set_aside`) and raises :class:`Interrupted`."""
    path = prepare_output(path, overwrite=overwrite)
    try:
        yield path
    except KeyboardInterrupt as exc:
        raise Interrupted(set_aside(path), getattr(exc, "what", "")) from None
