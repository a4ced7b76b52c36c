"""Evaluation: classification metrics, ROC curves and the figures that show them."""
