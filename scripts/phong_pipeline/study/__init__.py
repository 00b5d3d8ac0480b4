"""The offline study of the models: the paper's claims and error curves (analysis), the refits (fit)."""
