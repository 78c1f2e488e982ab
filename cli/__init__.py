"""The ``twin`` command line, above every package: robots < control < twin < learning < cli.

:mod:`cli.main` builds the parser from :data:`cli.main.COMMAND_MODULES`; each module in
:mod:`cli.commands` adds one subcommand.
"""
