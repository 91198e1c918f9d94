"""Scoring renders against references: ``deltafield compare``, flicker of
sequences (:mod:`.metrics`), frame timing (:mod:`.timing`), and the evaluation
of every method against the path tracer (docs/evaluation.md, driven by
scripts/evaluate.py): :mod:`.references` (the cached references),
:mod:`.runs` (a method at a setting, dir at dlpv's frame time, flicker),
:mod:`.experiment` (one scene's evaluation), :mod:`.report` (results.json,
the tables) and :mod:`.figures` (matplotlib: ``deltafield[plots]``).

Only :mod:`.metrics` is imported here; the others on demand."""

from .metrics import Result, compare, compare_folders, flicker, load_result, psnr_db, relative_delta_error

__all__ = ["Result", "compare", "compare_folders", "flicker", "load_result", "psnr_db", "relative_delta_error"]
