"""The simulated sensors of Max: joint encoders, body rate gyro, foot switches."""
from maxloop.sim.plant.sensors.encoder import EncoderParams, QuadratureEncoders
from maxloop.sim.plant.sensors.foot_switch import FootSwitch, FootSwitchParams
from maxloop.sim.plant.sensors.gyro import Gyro, GyroParams

__all__ = [
    "EncoderParams", "QuadratureEncoders", "FootSwitch", "FootSwitchParams", "Gyro", "GyroParams",
]
