"""The dialect, imported the one way this project does it: MAVLINK20 set first
(so mavutil, if imported later, agrees on MAVLink 2), pymavlink's MAVLink 2
`common`, and the newer messages of protocol.mavlink_ext registered with it."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2

from protocol import mavlink_ext

mavlink_ext.register()  # newer messages and fields decode with every parser of the project

__all__ = ["mavlink2"]
