"""The browser ground station (``spherepilot-gcs web``): a Starlette app on the same core as the
command line (``ground.link``, ``ground.commands``, ``ground.status``, ``ground.run_command``,
``ground.run_views``), live telemetry over server-sent events, uPlot charts vendored in
``static/vendor`` (MIT, its licence beside it)."""
