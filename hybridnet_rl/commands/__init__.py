"""The command line's subcommands, one module each (``generate``, ``solve``, ``benchmark``,
``label``, ``train``, ``plot``, ``show``, ``demo``), and what they share: the problems they run
on (:mod:`~hybridnet_rl.commands.problems`), how they run a method
(:mod:`~hybridnet_rl.commands.runs`) and what they write (:mod:`~hybridnet_rl.commands.output`)."""
