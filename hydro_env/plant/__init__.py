"""The numba plant: one module per block of the thesis model (chapter 3); kernel.py assembles them."""
