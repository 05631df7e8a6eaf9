"""Predictor training: dynamic temporal sampling, losses ("actors"), the generic trainer loop and
atomic resumable checkpoints. Entry point: ``pvtpp train`` (:mod:`pvtpp.train.cli`)."""
