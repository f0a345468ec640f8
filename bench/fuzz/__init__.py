"""``make fuzz``: hostile inputs against the real onboard parts, counted per target.

A seeded, hypothesis-free fuzzer (``random.Random``: a few microseconds per input, so 100,000+
inputs fit in minutes on two cores) over the same inputs as ``tests/unit/fuzz`` (which stays
the short, shrinking, property-based part of ``make test``). Every target runs the real code:
the MAVLink endpoint with a real Vehicle, the CAN drive client, the IMU and RTK readers, the
vehicle armed on hostile sensors, the configuration and gains-file loaders. A crash is any
exception other than the target's documented refusal; a violation is a broken property
(torque outside the limits, a non-finite value stored, an unsafe vehicle state).
"""
