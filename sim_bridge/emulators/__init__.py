"""Device emulators of the simulator, as pure logic (no sockets, no clocks):

- :mod:`~sim_bridge.emulators.drive`: ODrive axes on CANSimple (``handle``/``tick`` frames);
- :mod:`~sim_bridge.emulators.imu`: Xsens MTi-300 MTData2 packets at 400 Hz;
- :mod:`~sim_bridge.emulators.rtk`: Trimble BD982 GGA/VTG/GST at 20 Hz;
- :mod:`~sim_bridge.emulators.battery`, :mod:`~sim_bridge.emulators.noise`,
  :mod:`~sim_bridge.emulators.motion`, :mod:`~onboard.sensors.geo`: their models;
- :mod:`~sim_bridge.emulators.pty`: the pseudo-terminal the serial devices write.

Every byte layout comes from :mod:`onboard.protocols`; nothing here imports the onboard
controllers, estimators or modes.
"""
