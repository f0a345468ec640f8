"""What the service is set up with: its configuration file (``config``), the devices it opens
(``devices``: the ``[devices]`` table or the simulator's endpoints JSON) and the bring-up tool
that opens them and reports (``probe``)."""
