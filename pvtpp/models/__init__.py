"""Neural network modules (pure nn.Module: tensors in, tensors out)."""
