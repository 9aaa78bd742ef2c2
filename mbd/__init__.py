"""Multibody finger: Pinocchio skeleton, Hill-type muscles, isometric and free simulations."""
from .model import FingerData, FingerModel, build_finger, new_data

__all__ = ["FingerModel", "FingerData", "build_finger", "new_data"]
