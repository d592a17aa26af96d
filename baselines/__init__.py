"""Scripts that compose the package: the paper's reproduction, demos, benchmarks."""
