"""One module per ``hvroc`` subcommand, each with ``add_parser(subparsers)`` and ``run(args)``.

``run`` is decorated with :func:`hvroc_ros.commands._run.command` (bad input: one line, exit 2);
the shared parser, option types and common options are in :mod:`hvroc_ros.commands._args`.
"""
