"""Learning: SAC in JAX and its replay buffer."""
