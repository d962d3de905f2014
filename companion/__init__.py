"""companion: a MAVLink flight companion for fixed-wing UAVs.

Method: Maillot, Boscain, Gauthier, Serres, "Lyapunov and minimum-time path planning for drones"
(HAL hal-00847812).
"""
