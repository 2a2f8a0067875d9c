"""The scheduling problem, in one place: what a problem is and how it is made, read, scored and
drawn.

* :mod:`~hybridnet_rl.problem.spec`: one problem (:class:`ProblemSpec`) and the batch TensorDict;
* :mod:`~hybridnet_rl.problem.base`: the interface every generator offers;
  :mod:`~hybridnet_rl.problem.generator`: the reference distributions, the presets and the one
  registry of generators (``get_generator``); :mod:`~hybridnet_rl.problem.mixture`: the training
  mixture; :mod:`~hybridnet_rl.problem.consistency`: the rejection rule's STN check;
* :mod:`~hybridnet_rl.problem.io`: the reference text format and the bundled test sets;
* :mod:`~hybridnet_rl.problem.humans`: human learning curves and the estimator;
* :mod:`~hybridnet_rl.problem.schedule`: the evaluator (schedule -> times, feasibility);
* :mod:`~hybridnet_rl.problem.partial`: the partial schedule the policies decode on;
* :mod:`~hybridnet_rl.problem.reward`: makespan and infeasibility -> reward;
* :mod:`~hybridnet_rl.problem.gantt`: the Gantt render.
"""

# The mixtures register themselves beside the presets: importing any part of the problem
# makes every named generator available to get_generator.
from hybridnet_rl.problem import mixture  # noqa: E402, F401
