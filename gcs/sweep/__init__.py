"""`gcs sweep`: robustness campaigns, thousands of closed-loop flights as distributions.

Pieces (each replaceable on its own):
- `space`: the `--vary` / `--grid` vocabulary, parsing with one-line errors, seeded sampling;
- `scenario`: one sample -> the truth model, trajectory, law and environment of one flight;
- `linkmodel`: the in-process link (delay, jitter, loss) on the measurement path;
- `single`: the one-by-one reference flight (today's `gcs.sim.run_closed_loop`);
- `engine` + `gcs.sweep.laws`: the batched engine (N vehicles on numpy arrays);
- `metrics`: the per-flight result columns (a registry: a new column is one entry);
- `executors`: local process pool and Dask, over chunks of (law, samples);
- `results`, `figures`, `worst`: CSV/JSON, PNGs, MCAP logs of the worst flights.

See docs/robustness.md.
"""
