"""The `spherepilot-gcs` subcommands, one module each (run, demo, logs, params, keygen,
fullstack-mc) and their shared options (common); ground/cli.py assembles the parser."""
