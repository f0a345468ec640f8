"""``spherepilot-sim tune``: the same derivative-free search, budget and cost for every
controller (docs/paper.md section 5: "a fair comparison tunes every controller with the same
optimiser and the same budget on the same cost").

- :mod:`~sim_bridge.tuning.space`: the bounded, mostly log-scaled search space per controller.
- :mod:`~sim_bridge.tuning.cost`: the cost (its docstring is the definition).
- :mod:`~sim_bridge.tuning.backends`: where evaluations run (a local process pool or a
  dask.distributed cluster).
- :mod:`~sim_bridge.tuning.driver`: scipy's differential evolution under an exact evaluation
  budget.
- :mod:`~sim_bridge.tuning.output`: the gains TOML and the onboard parameter file.
- :mod:`~sim_bridge.tuning.cli`: the subcommand.
"""
