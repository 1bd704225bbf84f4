"""Performance benchmarks of trailer-twin (``make bench`` -> ``python -m benchmarks``).

The measurements live here, one module per package measured (``twin_bench``, ``datagen_bench``,
``training_bench``, ``mpc_bench``, ``planner_bench``; the DDS one is ``ros2edge.bench``); each
makes the small seeded data it needs, so a fresh clone runs them all. ``harness`` lists the sections
(:data:`harness.SECTIONS`), runs them, checks the numbers against the targets and writes
``reports/bench.json`` with exactly the keys of docs/architecture.md (a failed section is an
``{"error": ...}`` entry, never a figure).
"""

from .harness import TARGETS, collect, format_table

__all__ = ["TARGETS", "collect", "format_table"]
