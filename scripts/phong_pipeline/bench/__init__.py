"""What things cost: the pipeline's speed (pipeline) and every method's cost (cost and its helpers)."""
