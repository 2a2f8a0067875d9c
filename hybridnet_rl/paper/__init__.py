"""Reproduction of the paper's Tables I-III (``hybridnet-rl benchmark --paper``), the learning
benchmarks beyond it, and the report of the ``benchmark`` and ``demo`` commands.

:func:`reproduce` runs every row (baselines, trained checkpoints, CP-SAT) on the small, medium
and large sets and writes ``paper_tables.md`` plus PNG plots; each column group holds our
number, the paper's, and the (clairvoyant, in Table II) CP-SAT optimum. Rows whose checkpoint
does not exist are printed as not trained. Modules: :mod:`~hybridnet_rl.paper.settings` (rows,
sizes, checkpoint mapping), :mod:`~hybridnet_rl.paper.runs` (execution, repeats, cache),
:mod:`~hybridnet_rl.paper.experiments` (Tables I, II), :mod:`~hybridnet_rl.paper.timing`
(Table III), :mod:`~hybridnet_rl.paper.tables` / :mod:`~hybridnet_rl.paper.plots` (output),
:mod:`~hybridnet_rl.paper.published` (the paper's numbers), :mod:`~hybridnet_rl.paper.document`
and :mod:`~hybridnet_rl.paper.reproduce` (the finished document, the entry point),
:mod:`~hybridnet_rl.paper.learning` and :mod:`~hybridnet_rl.paper.learning_anchors` (the learning
benchmarks), :mod:`~hybridnet_rl.paper.report` (the commands' table and bar charts).
"""

from hybridnet_rl.paper.reproduce import reproduce
from hybridnet_rl.paper.settings import DEFAULT_CHECKPOINTS, QUICK, QUICK_OUT_DIR, PaperSettings

__all__ = ["DEFAULT_CHECKPOINTS", "QUICK", "QUICK_OUT_DIR", "PaperSettings", "reproduce"]
