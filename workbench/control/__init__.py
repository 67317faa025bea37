"""The controller: the inner loop (LQR, observer, feedforward), the Q-filter, the learning filter
and the lifted closed loop."""
