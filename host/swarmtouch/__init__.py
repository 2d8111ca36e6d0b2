"""SwarmTouch: impedance-controlled Crazyflie swarm guided by the hand, with a vibrotactile glove."""

__version__ = "0.1.0"
