"""The comparison's figures (metrics), the predicted error (prediction) and FLIP (flip, flip_kernel)."""
