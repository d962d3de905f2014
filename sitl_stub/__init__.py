"""sitl_stub: a kinematic MAVLink simulator that behaves like ArduPlane and PX4.

It never imports ``companion``: the two meet only over MAVLink.
"""
