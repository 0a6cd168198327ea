"""The method of Losey & O'Malley (ACM THRI 2019): LQR control extended with learning (LQR+L).

Pure math: trajectory families with their Jacobians, the learning rule (Eq. 9-11), LQR gains
(Eq. 12) and the interaction strategies. No threads, no I/O, no clocks.
"""
