"""Variants of the paper's dispatch (1)-(9): control modes at the PCC (modes), a frequency
reserve (reserve), starting and stopping turbines (startstop) and the deload search with the
turbines' set-points (deload). Each states what it adds to the base problem."""
