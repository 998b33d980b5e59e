"""The ``uavap`` subcommands, one function ``cmd_NAME(args) -> int`` each (exit code).

:mod:`uavap.cli` builds the parser and calls them; they import the library, never the CLI.
Modules: :mod:`~uavap.commands.solve`, :mod:`~uavap.commands.scenario` (``validate``,
``new``, ``optimum``, ``power-model``), :mod:`~uavap.commands.results` (``check``, ``plot``,
``animate``, ``export``), :mod:`~uavap.commands.reproduce`, :mod:`~uavap.commands.sweep`
(``sweep``, ``sweep-plot``) and :mod:`~uavap.commands.common` (exit codes, the usage error).
Heavy packages (checks, plotting, reproduce, sweeps) load inside the commands that need them.
"""
