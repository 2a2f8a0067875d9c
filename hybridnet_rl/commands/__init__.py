"""The command line's subcommands, one module each (``generate``, ``solve``, ``benchmark``,
``train``, ``show``, ``demo``, ``label``) and their shared arguments and problem loading
(:mod:`~hybridnet_rl.commands.common`)."""
