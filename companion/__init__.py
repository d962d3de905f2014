"""companion: MAVLink flight companion for fixed-wing UAVs (Maillot et al., hal-00847812)."""
