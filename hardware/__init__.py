"""The physical side of chelonia: servo profiles, printed horns, servo bus, camera reward, resets.

Its modules log to the `hardware` logger tree (the servo bus: hardware.servo); with no handler configured by
the application nothing is shown, warnings included (a NullHandler, as the logging HOWTO advises libraries)."""

import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())
