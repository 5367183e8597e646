"""``pfm-benchmark``, the benchmark harness of lerobot-pointflowmatch: a distribution of its own
beside the plugin (``benchmarking/``, installed by ``make setup``; the plugin's wheel holds none
of it).

- :mod:`.cli`: the command line, one invocation from its arguments to its report;
- :mod:`.budgets`: the methods compared and the budget presets; :mod:`.settings`: one invocation's
  :class:`~.settings.Settings`;
- :mod:`.runner`: the grid of sub-runs; :mod:`.subrun`: one sub-run (task, seed, method), its
  demos, training and evaluations; :mod:`.commands`: the CLI commands they run; :mod:`.measure`:
  latency and the rollouts without a policy; :mod:`.rundir`: the run directory's files;
  :mod:`.provenance`: commit, software, machine;
- :mod:`.record`: the record of the runs (``results.json``); :mod:`.locks`: processes side by side;
- :mod:`.report`: the record to ``docs/RESULTS*.md``.
"""
