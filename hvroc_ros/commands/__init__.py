"""One module per ``hvroc`` subcommand, each with ``add_parser(subparsers)`` and ``run(args)``."""
