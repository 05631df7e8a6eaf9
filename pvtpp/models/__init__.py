"""Neural network modules (backbones, necks, heads, Siamese trackers, predictor networks).

Importing this package is light; each submodule imports torch itself.
"""
