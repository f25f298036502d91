"""The ``ancf`` command line (entry point ``ancf = ancf_core.cli:main``).

The command line layer: the only part of ``ancf_core`` that imports ``helicoseir_study``
and ``fmu`` (lazily, when their subcommand is invoked). ``dispatch`` holds the parser,
the dispatch and the error reporting; ``common`` and ``types`` what the subcommands
share; one module per subcommand: ``scenes``, ``static``, ``modes``, ``simulate``,
``identify``, ``report``, ``sweep`` with its study table ``sweep_studies``.
"""

from ancf_core.cli.dispatch import main

__all__ = ["main"]
