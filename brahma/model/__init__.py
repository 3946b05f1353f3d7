"""The hand: parameters, URDF/MJCF export, kinematics, dynamics, actuators and sensors."""
