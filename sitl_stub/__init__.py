"""sitl_stub: kinematic MAVLink simulator behaving like ArduPlane and PX4 (never imports companion)."""
