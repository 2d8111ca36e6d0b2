"""The tactile-pattern user study: run the paper's recognition experiment and analyse it.

- :mod:`~swarmtouch.study.patterns`: the patterns presented and their answer keys.
- :mod:`~swarmtouch.study.design`: the balanced, randomised trial order.
- :mod:`~swarmtouch.study.session`: the session's plan and CSV, written so nothing is lost.
- :mod:`~swarmtouch.study.stimulus`, :mod:`~swarmtouch.study.runner`, :mod:`~swarmtouch.study.keys`:
  the glove and the participant's keyboard during training and trials.
- :mod:`~swarmtouch_sim.study_glove`: the glove emulator for dry runs.
- :mod:`~swarmtouch.study.trials`, :mod:`~swarmtouch.study.analysis` (and its :mod:`~swarmtouch.study.results`), :mod:`~swarmtouch.study.report`:
  reading session CSVs, the statistics, the Markdown report and plots.
"""
