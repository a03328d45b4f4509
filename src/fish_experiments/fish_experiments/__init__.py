"""The experiments, above the start layer (fish_bringup): docs/results.md, the three-robot study, the
verdicts, the benches' shared harness, and the executors their episodes run on (local pool or Ray)."""
