"""Control laws: the paper's multi-objective PID (PALS-PID), the feedforward
compensation models and their beta conversion, limits, and ``Controller.update``."""
