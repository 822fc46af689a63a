"""Instances from masks: fruit components and moment ellipses with poles (003 §2.4), branch
obstacles with widths (004 §3)."""

from __future__ import annotations

from pomona.detect.instances import (
    FRUIT_DATA_COLUMNS,
    branch_instances,
    clean_mask,
    fruit_instances,
    split_touching_fruit,
)

__all__ = [
    "FRUIT_DATA_COLUMNS",
    "branch_instances",
    "clean_mask",
    "fruit_instances",
    "split_touching_fruit",
]
