"""Alternative flight backends (the default pymavlink path lives in gcs.flight)."""
