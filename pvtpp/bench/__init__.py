"""e-LAE: the extended latency-aware benchmark (runner, latency profiles, pairing, metrics, reports)."""
