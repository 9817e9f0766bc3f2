"""The command-line tools, one module each (``add_arguments(parser)``, ``run(args)``)."""
