"""The sampler's compiled (numba) kernels, one group-action step per scheme."""
