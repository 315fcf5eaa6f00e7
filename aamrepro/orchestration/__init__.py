"""Orchestration: studies, the data layout, the Ray runner, the notebooks and the command line.

Modules: ``studies`` (model §18 studies of a params file, run keys), ``layout`` (the
pipeline's folders), ``runner`` (training and evaluation as Ray tasks), ``reaper`` (no process
outlives its parent), ``study_eval`` (every grid of one study), ``study_degradation`` (every
policy of one study along the degradation axis), ``study_data`` (a study's folders loaded for
the report), ``manifest`` (a study's manifest of its runs, ``data/<study>/runs.json``),
``reports`` (the ``reports:`` block and the ``publish:`` list of a params file), ``prologue``
(what every notebook opens with), ``dvcdeps`` (dvc.yaml's module dependencies), ``cli``
(``python -m aamrepro``). The top floor: imports every other part, and nothing imports it.
"""
