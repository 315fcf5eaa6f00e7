"""The study: evaluation, baselines, analysis, figures and the report (model §13-18).

Modules: ``evaluate`` (the 90-scenario grid), ``tables`` (the evaluation tables on disk),
``baselines`` (maintain, random, geometric, DQN policies), ``analysis`` (model §14), ``plots``
(F1-F10), ``claims`` and ``report`` (the paper's claims C1-C12, their verdict rules and the
Markdown rendering), ``studies`` (model §18 studies), ``pipeline`` (the notebooks' view of
``params.yaml``), ``paper`` (the paper's numbers), ``cli``. Imports ``aamrepro.learn``,
``aamrepro.sim`` and the top level.
"""
