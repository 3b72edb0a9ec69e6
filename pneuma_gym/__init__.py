"""pneuma-gym: simulator, controllers and Gymnasium environments for 3-DoF pneumatic
parallel mechanisms (Huang et al., Actuators 2024, 13, 89)."""

__version__ = "0.1.0"
