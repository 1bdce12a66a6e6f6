"""Gimbal link: the host side of GBL1 (the native protocol) and MAVLink Gimbal Protocol v2.
:mod:`~er_core.gimbal.gbl1` is the codec, :mod:`~er_core.gimbal.crc` its CRCs."""
