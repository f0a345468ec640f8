"""The browser ground station (``spherepilot-gcs web``): a Starlette app on the same core as the
command line (``ground.mavlink.link``, ``ground.mavlink.commands``, ``ground.mavlink.status``,
``ground.commands.run``, ``ground.analysis.run_views``), live telemetry over server-sent events,
uPlot charts vendored in ``static/vendor`` (MIT, its licence beside it)."""
