"""`gcs` subcommands: each module has `add_arguments(parser)` and `run(args) -> int`.

Modules import their heavy dependencies (matplotlib, mavsdk, ...) inside `run`, so that
`gcs --help` stays fast.
"""
