"""Linear models, eigenstructure assignment, the servo controller, LQR, references."""
