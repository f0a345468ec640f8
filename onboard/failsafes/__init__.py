"""The failsafes: what stops or holds the robot when something is wrong.

Arming checks and limits (``checks``), the GCS-loss failsafe (``gcs_loss``), the estimator
failsafe (``estimator``), the lost-drive brake (``drive_loss``), the drive-axis watch
(``drive_axis_watch``), the loop watchdog (``loop_watchdog``) and the exit for a supervisor when
devices are gone (``device_watch``).
"""
