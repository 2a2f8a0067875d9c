"""What a user runs: solvers, policies and their combinations, by name, for one run's settings.

* :mod:`~hybridnet_rl.methods.build`: the name -> method table, :func:`build_method`, and
  :class:`PolicyMethod` (a policy used as a scheduler);
* :mod:`~hybridnet_rl.methods.search`: ``hybridnet-search``, a policy's samples improved by
  local search and hinted CP-SAT.
"""

from hybridnet_rl.methods.build import (
    COMBINED,
    POLICY_OPTIONS,
    PolicyMethod,
    build_method,
    check_method_name,
    method_names,
    takes_checkpoint,
)

__all__ = [
    "COMBINED",
    "POLICY_OPTIONS",
    "PolicyMethod",
    "build_method",
    "check_method_name",
    "method_names",
    "takes_checkpoint",
]
