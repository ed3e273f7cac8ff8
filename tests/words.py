"""Comparing ACIP samples held as float32 words (``estimator.records.SAMPLE_WORD``) with a
float64 reference: equal up to one unit in the word's last place (where the reference's
float64 round-off straddles a rounding boundary) plus the reference's own tolerance."""

from __future__ import annotations

import numpy as np

from estimator.records import SAMPLE_WORD


def word_spacing(values) -> np.ndarray:
    """One unit in the last place of each value's word."""
    return np.spacing(np.abs(np.asarray(values, float)).astype(SAMPLE_WORD)).astype(float)


def within_words(got, want, atol: float = 0.0) -> bool:
    """Every |got − want| ≤ one word's spacing at |want| + ``atol``."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    return bool(np.all(np.abs(got - want) <= word_spacing(want) + atol))
