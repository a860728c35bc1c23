"""The evaluation: the SeGuE paper's Tables I-III, run as one command (``python3 -m segue.eval``).

* :mod:`segue.eval.experiments`: worlds, start poses, method configurations, tables, episodes;
* :mod:`segue.eval.runner`: the process pool, result files (CSV, JSON, resume), progress bars;
* :mod:`segue.eval.tables`: mean ± std over seeds, Markdown tables in the paper's format;
* :mod:`segue.eval.figures`: maps with trajectories, metric curves, sampler sweeps (PNG);
* :mod:`segue.eval.report`: ``docs/results.md`` with the claims checked on the data;
* :mod:`segue.eval.paper`: the paper's own numbers (only those known here).

See docs/evaluation.md.
"""
