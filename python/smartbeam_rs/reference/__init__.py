"""Pure NumPy/SciPy twins of the Rust kernels.

Slow and obviously correct: used by the parity tests and as the benchmark
baseline. The fast path never imports this package.
"""
