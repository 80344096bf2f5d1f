"""Control laws: the paper's sliding-mode laws (smc4, smc2) and the baselines (ff, pid, se3)."""
